"""The command line of the project's nodes: their own options before `--ros-args`, rcl's after.

Every console script answers `--help` (usage, and for a node its parameters from their
spec) before rclpy is initialised, so asking for help never starts ROS.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Sequence

from csom_mapper.core.params import ParamSpec
from csom_mapper.pipeline.settings import parameters_help

__all__ = ['node_parser', 'split_ros_args']


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the tool's own arguments, the arguments for rclpy.init) from a full argv.

    Only what follows `--ros-args` goes to rcl: the legacy `OLD:=NEW` form that
    `remove_ros_args` strips and rcl applies would swallow bag_play's own `--remap OLD:=NEW`.
    """
    argv = list(argv)
    if '--ros-args' in argv:
        cut = argv.index('--ros-args')
        return argv[1:cut], [argv[0], *argv[cut:]]
    return argv[1:], argv[:1]


def node_parser(prog: str, description: str,
                specs: Iterable[ParamSpec]) -> argparse.ArgumentParser:
    """A node's parser: no options but -h, whose text lists the node's parameters."""
    epilog = (f'ROS arguments follow --ros-args, e.g.\n  {prog} --ros-args -p NAME:=VALUE '
              '--params-file FILE.yaml -r __ns:=/robot1\n\nparameters:\n'
              + parameters_help(specs))
    return argparse.ArgumentParser(prog=prog, usage=f'{prog} [-h] [--ros-args ...]',
                                   description=description, epilog=epilog,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
