"""`bag_record`: record topics to rosbag2 (MCAP default) from raw subscriptions, never decoding.

    bag_record -o run1 --topics /gps/fix /imu/data
    bag_record --regex '^/ir/' --storage sqlite3
    bag_record --all

- Topics are discovered every `--poll` seconds, so a topic that appears later is picked up.
- The subscription QoS matches the publishers (rosbag2's rule): reliable only if every
  publisher is reliable, transient local only if every one is; the publishers' offered
  profiles are recorded in the bag.
- The log time of a message is its receive time on the node's clock (honours use_sim_time).
- SIGINT and SIGTERM stop the recording: messages already received by DDS are drained, the
  bag is closed (metadata written), and a summary of counts is printed.
- What DDS reports missed is counted per topic (csom_mapper.ros.qos_events: samples lost,
  publishers with incompatible QoS, whose messages never arrive: a best-effort publisher
  that appears on a topic recorded reliably), printed in the summary and stored in the
  bag's metadata `custom_data` as `bag_record.lost.<topic>` and
  `bag_record.incompatible_qos.<topic>` (decimal strings) for every recorded topic.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import re
import sys
from collections.abc import Sequence
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rosbags.interfaces import Qos

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.writer import STORAGES, BagWriter, make_qos
from csom_mapper.pipeline.channels import absolute_topic
from csom_mapper.ros.node_cli import split_ros_args
from csom_mapper.ros.node_params import warn_unknown_overrides
from csom_mapper.ros.qos_events import DdsLosses
from csom_mapper.ros.rclpy_compat import take_queued
from csom_mapper.ros.shutdown import StopSignals, drain, init, release, spin_until_stopped

# Subscription history: deep enough that a burst at 5,000 msg/s never overwrites a sample
# before the callback takes it (KEEP_LAST drops the oldest when the reader falls behind).
SUBSCRIPTION_DEPTH = 5000
TAKE_BATCH = 500  # queued messages taken per callback before other callbacks get a turn


#: 'pkg/msg/Type' (or srv, action): what a type name from a bag or the graph may look like.
_TYPE_NAME = re.compile(r'([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/[A-Za-z][A-Za-z0-9_]*')


def _interface_package(package: str, kind: str) -> bool:
    """Whether `package` is a rosidl-generated interface package with a `kind` module.

    Decided from its files, without importing it: a type name comes from a bag or from the
    graph, and importing the module it names runs that module's code ('this/msg/X' would
    import `this`; any installed top-level module could be named so).
    """
    try:
        spec = importlib.util.find_spec(package)  # a top-level name: found, not imported
    except (ImportError, ValueError):
        return False
    for folder in (spec.submodule_search_locations or ()) if spec is not None else ():
        init = Path(folder) / kind / '__init__.py'
        try:
            if f'from {package}.{kind}._' in init.read_text(encoding='utf-8'):
                return True
        except (OSError, UnicodeDecodeError):
            continue
    return False


def message_class(msgtype: str) -> Any:
    """The Python message class of 'pkg/msg/Type' (rosidl_runtime_py when present).

    BagError unless the name is a ROS type name of an installed interface package (checked
    before anything is imported, see `_interface_package`).
    """
    match = _TYPE_NAME.fullmatch(msgtype)
    if match is None:
        msg = f'not a ROS 2 message type name: {msgtype!r}'
        raise BagError(msg)
    if not _interface_package(match.group(1), match.group(2)):
        msg = f'message type {msgtype} is not installed (no interface package {match.group(1)})'
        raise BagError(msg)
    try:
        from rosidl_runtime_py.utilities import get_message  # optional: full ROS installs
    except ImportError:
        get_message = None
    if get_message is not None:
        try:
            return get_message(msgtype)
        except (ImportError, AttributeError, ValueError):
            msg = f'message type {msgtype} is not installed'
            raise BagError(msg) from None
    parts = msgtype.split('/')
    if len(parts) != 3:
        msg = f'not a ROS 2 message type name: {msgtype!r}'
        raise BagError(msg)
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        msg = f'message type {msgtype} is not installed (no Python module {package}.{kind})'
        raise BagError(msg) from None


def offered_qos(info: TopicEndpointInfo) -> Qos:
    """The rosbags form of a publisher's offered QoS profile, as rosbag2 records it."""
    q = info.qos_profile
    return make_qos(
        reliability=q.reliability.name,
        durability=q.durability.name,
        history=q.history.name,
        depth=q.depth,
        deadline_ns=q.deadline.nanoseconds,
        lifespan_ns=q.lifespan.nanoseconds,
        liveliness=q.liveliness.name,
        liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions,
    )


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """A profile compatible with every publisher that loses nothing the publishers offer."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class BagRecordNode(Node):
    """Subscribes raw to the selected topics as they appear and writes what arrives."""

    def __init__(
        self,
        output: Path,
        *,
        storage: str = 'mcap',
        topics: Sequence[str] = (),
        regex: str | None = None,
        record_all: bool = False,
        poll_s: float = 0.2,
    ) -> None:
        """Create the bag and start discovering topics."""
        super().__init__('bag_record')
        self.topics = {absolute_topic(t) for t in topics}
        self.regex = re.compile(regex) if regex else None
        self.record_all = record_all
        self.writer = BagWriter(output, storage=storage)
        self.writer.open()
        self.received = 0
        self.losses = DdsLosses(self.get_logger())
        self._raw_subscriptions: dict[str, Any] = {}
        self._rejected: set[str] = set()
        self._closed = False
        self.get_logger().info(f'recording to {output} ({storage})')
        self.discover_timer = self.create_timer(poll_s, self.discover)
        try:
            self.discover()
        except BaseException:
            self.writer.close()
            raise

    def selected(self, name: str) -> bool:
        """Whether a topic is one the user asked for."""
        if name in self.topics:
            return True
        if self.regex is not None and self.regex.search(name):
            return True
        return self.record_all and not topic_or_service_is_hidden(name)

    def discover(self) -> None:
        """Subscribe to every selected topic that has publishers and is not recorded yet."""
        for name, types in self.get_topic_names_and_types():
            if name in self._raw_subscriptions or name in self._rejected or not self.selected(name):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # its QoS is unknown until a publisher appears
            if len(types) != 1:
                self._reject(name, f'has several types {types}')
                continue
            try:
                self._subscribe(name, types[0], publishers)
            except BagError as err:
                self._reject(name, str(err))

    def _subscribe(self, name: str, msgtype: str, publishers: list[TopicEndpointInfo]) -> None:
        cls = message_class(msgtype)
        self.writer.add_topic(name, msgtype, qos=[offered_qos(p) for p in publishers])
        qos = subscription_qos(publishers)
        self._raw_subscriptions[name] = self.create_subscription(
            cls, name, partial(self.on_message, name), qos, raw=True,
            event_callbacks=self.losses.watch(name),
        )
        self.get_logger().info(
            f'recording {name} ({msgtype}, {qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})'
        )

    def _reject(self, name: str, reason: str) -> None:
        self._rejected.add(name)
        self.get_logger().warning(f'not recording {name}: {reason}')

    def on_message(self, topic: str, data: bytes) -> None:
        """Write one serialized message at its receive time, then take what else is queued."""
        clock = self.get_clock()
        self.writer.write(topic, clock.now().nanoseconds, data)
        self.received += 1
        # One executor round trip per message tops out near 3,000 msg/s on Jazzy's Python
        # executor; taking the queued backlog here (as the executor itself takes) does not.
        for queued in take_queued(self._raw_subscriptions[topic], TAKE_BATCH):
            self.writer.write(topic, clock.now().nanoseconds, queued)
            self.received += 1

    def close_bag(self) -> str:
        """Close the bag (once) and return the summary of what it holds."""
        if self._closed:
            return ''
        self._closed = True
        losses = self.losses
        for name in sorted(losses.lost):
            self.writer.set_custom_data(f'bag_record.lost.{name}', str(losses.lost[name]))
            self.writer.set_custom_data(f'bag_record.incompatible_qos.{name}',
                                        str(losses.incompatible[name]))
        self.writer.close()
        lines = [
            f'bag_record: wrote {self.writer.message_count} message(s) on '
            f'{len(self.writer.counts)} topic(s) to {self.writer.path} ({self.writer.storage})'
        ]
        lines += [f'  {name}: {count}{self._missed(name)}'
                  for name, count in sorted(self.writer.counts.items())]
        lines += [f'  not recorded: {name}' for name in sorted(self._rejected)]
        lines.append(f'bag_record: DDS reported {losses.describe()}')
        return '\n'.join(lines)

    def _missed(self, name: str) -> str:
        """', lost N, K incompatible publisher(s)' for a topic's summary line (nonzero only)."""
        lost = self.losses.lost.get(name, 0)
        incompatible = self.losses.incompatible.get(name, 0)
        return ((f', lost {lost}' if lost else '')
                + (f', {incompatible} incompatible publisher(s)' if incompatible else ''))

    def finish(self) -> None:
        """Close the bag and print the summary (once)."""
        summary = self.close_bag()
        if summary:
            print(summary, flush=True)

    def destroy_node(self) -> None:
        """Close the bag and print the summary before the node goes."""
        self.finish()
        super().destroy_node()


def build_parser() -> argparse.ArgumentParser:
    """The command line of bag_record."""
    parser = argparse.ArgumentParser(prog='bag_record', description=__doc__.splitlines()[0])
    parser.add_argument(
        '-o',
        '--output',
        type=Path,
        default=None,
        help='bag folder to create (default rosbag2_YYYY_MM_DD-HH_MM_SS)',
    )
    parser.add_argument('-s', '--storage', choices=sorted(STORAGES), default='mcap')
    parser.add_argument('--topics', nargs='+', default=[], metavar='T', help='topics to record')
    parser.add_argument('-e', '--regex', default=None, help='record topics matching this RE')
    parser.add_argument('-a', '--all', action='store_true', help='record every visible topic')
    parser.add_argument(
        '--poll', type=float, default=0.2, help='topic discovery period in seconds (default 0.2)'
    )
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM, then close the bag properly.

    rclpy's own signal handler would shut the context down at once and lose the messages
    still queued in DDS (csom_mapper.ros.shutdown); here SIGINT/SIGTERM only ask to stop,
    the loop then drains and closes the bag.
    """
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    opts = build_parser().parse_args(own)
    if not (opts.topics or opts.regex or opts.all):
        build_parser().error('choose what to record: --topics T ..., --regex RE or --all')
    output = opts.output or Path(datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    with StopSignals() as stop:
        init(ros_args)
        try:
            node = BagRecordNode(
                output,
                storage=opts.storage,
                topics=opts.topics,
                regex=opts.regex,
                record_all=opts.all,
                poll_s=opts.poll,
            )
        except BagError as err:
            print(f'bag_record: {err}', file=sys.stderr)
            rclpy.try_shutdown()
            return 1
        warn_unknown_overrides(node)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            spin_until_stopped(executor, stop)
            # what DDS already holds after a stop request: messages and loss events
            drain(executor, lambda: (node.received, node.losses.events))
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:  # the bag is closed before DDS teardown, which has a watchdog
            release('bag_record', executor, [node], close=node.finish)
    return 0


if __name__ == '__main__':
    sys.exit(main())
