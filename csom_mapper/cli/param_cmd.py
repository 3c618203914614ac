"""`csom param`: a running node's parameters from a terminal without `ros2` (as `ros2 param`).

    csom param list /mapper_node
    csom param get /mapper_node learning_rate
    csom param set /mapper_node learning_rate 0.2      # validated by the node: it may refuse
    csom param describe /mapper_node link_radius

NODE is the node's name, with its namespace (/robot1/mapper_node); a bare name is in /. A
VALUE is read as YAML, as `ros2 param set` reads it. The node is looked for in
ROS_DOMAIN_ID or `--domain-id` for at most `--timeout` seconds. Exit 0 done; 1 the node
refused the value or has no such parameter (the nearest name is suggested); 2 no node
answered: one line on stderr naming the nodes this domain has.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from csom_mapper.ros.ros_env import join_user_graph

if TYPE_CHECKING:  # rclpy is imported when the command runs, not when csom lists its tools
    from rcl_interfaces.msg import ParameterDescriptor

    from csom_mapper.ros.param_client import ParamClient


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The actions of `csom param` and their arguments."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('node', metavar='NODE', help='the node, e.g. /mapper_node')
    common.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID of the node (default: the environment, else 0)')
    common.add_argument('--timeout', type=float, default=5.0,
                        help='seconds to wait for the node to appear and answer (default 5)')
    actions = parser.add_subparsers(dest='action', required=True, metavar='ACTION')
    listing = actions.add_parser('list', parents=[common], help='the names of its parameters')
    listing.add_argument('--json', action='store_true', help='names and values as JSON')
    get = actions.add_parser('get', parents=[common], help="a parameter's value")
    get.add_argument('name', metavar='NAME')
    get.add_argument('--json', action='store_true', help='the value as JSON')
    setter = actions.add_parser('set', parents=[common], help='change a parameter live')
    setter.add_argument('name', metavar='NAME')
    setter.add_argument('value', metavar='VALUE', help="the new value, as YAML ('0.2', 'true')")
    describe = actions.add_parser('describe', parents=[common],
                                  help='type, range, read-only flag and description')
    describe.add_argument('name', metavar='NAME')


def run(args: argparse.Namespace) -> int:
    """Run one action; the exit codes are the module docstring's."""
    # Imported here: rclpy loads only when a node is asked, not for `csom --help`.
    from csom_mapper.ros.param_client import ParamClient, UnknownParameter, nodes_seen
    from csom_mapper.ros.service_client import GraphClient, NoAnswer  # rclpy too

    domain = join_user_graph(args.domain_id)
    with GraphClient('csom_param') as client:
        params = ParamClient(client, args.node, timeout=args.timeout)
        try:
            return _act(params, args)
        except NoAnswer as exc:
            nodes = nodes_seen(client)
            seen = f'nodes seen: {", ".join(nodes)}' if nodes else 'no node seen'
            print(f'csom param: {exc} (ROS_DOMAIN_ID {domain}; {seen})', file=sys.stderr)
            return 2
        except UnknownParameter as exc:
            print(f'csom param: {exc}', file=sys.stderr)
            return 1


def _act(params: ParamClient, args: argparse.Namespace) -> int:
    if args.action == 'list':
        names = params.names()
        if args.json:
            print(json.dumps({name: params.get(name) for name in names}))
        else:
            print('\n'.join(names))
        return 0
    if args.action == 'get':
        value = params.get(args.name)
        print(json.dumps(value) if args.json else _text(value))
        return 0
    if args.action == 'describe':
        print(_described(params.describe(args.name)))
        return 0
    ok, reason = params.set(args.name, args.value)
    if not ok:
        print(f'csom param: {params.node_name} refused {args.name} = {args.value}: '
              f'{reason or "no reason given"}', file=sys.stderr)
        return 1
    print(f'{params.node_name}: {args.name} set to {_text(params.get(args.name))}')
    return 0


def _text(value: Any) -> str:
    """A value as a terminal shows it: YAML-like flow (strings bare, lists in brackets)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ', '.join(_text(v) for v in value) + ']'
    return 'null' if value is None else str(value)


def _described(desc: ParameterDescriptor) -> str:
    """The descriptor in a few lines, as `ros2 param describe` gives it."""
    from csom_mapper.ros.param_client import type_name  # with rclpy, as in run()

    lines = [f'{desc.name}: {type_name(desc.type)}{", read-only" if desc.read_only else ""}']
    if desc.description:
        lines.append(f'  {desc.description}')
    for r in (*desc.floating_point_range, *desc.integer_range):
        lines.append(f'  range [{r.from_value}, {r.to_value}]'
                     + (f' step {r.step}' if r.step else ''))
    if desc.additional_constraints:
        lines.append(f'  constraints: {desc.additional_constraints}')
    return '\n'.join(lines)
