"""`bag_play BAG`: publish a rosbag2 recording's messages (raw bytes) with their original timing.

    bag_play run1 --clock --rate 2
    bag_play run1 --topics /gps/fix --remap /gps/fix:=/robot1/gps/fix --loop
    bag_play run1 --wait-for-subscribers 1 --start-delay 0.5

- Messages are published as recorded (serialized CDR, never decoded) at their log-time
  offsets divided by `--rate`.
- `--clock [HZ]` publishes rosgraph_msgs/Clock from the bag times: just before every message
  and at HZ (default 40) while waiting between messages, so `use_sim_time` nodes follow.
- Each topic's publisher takes reliability, durability and depth from the bag's recorded
  `offered_qos_profiles` (reliable / transient local only when every recorded publisher was);
  a bag without profiles gets reliable, volatile.
- Types the bag's type store lacks, or that are not installed, are skipped with a warning.
- A type whose fields differ from the installed one (a Humble `sensor_msgs/Range` has no
  `variance`) would reach no subscriber (its bytes do not decode as the installed type): its
  messages are decoded with the bag's type store and published as the installed class, field
  by field, a missing field at its default (`to_installed`). Equal layouts play as recorded.
- Exits when done (after the subscribers acknowledged what was sent), unless `--loop`.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Nodetype, Qos, QosDurability, QosReliability
from rosgraph_msgs.msg import Clock

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagReader, BagTopic, open_bag
from csom_mapper.ros.bag_record import message_class
from csom_mapper.ros.node_cli import split_ros_args
from csom_mapper.ros.node_params import warn_unknown_overrides
from csom_mapper.ros.shutdown import StopSignals, init, release, spin_until_stopped
from msg_defs.types import jazzy_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

ACK_WAIT_S = 5.0  # cap on waiting for subscribers to acknowledge the last messages
MIN_VOLATILE_DEPTH = 100  # a burst at high rate must not overwrite unsent samples
MATCH_SETTLE_S = 0.3  # after subscribers appear, before the first message


def publisher_qos(profiles: Sequence[Qos]) -> QoSProfile:
    """The rclpy profile to replay a topic with, from its recorded offered profiles."""
    if not profiles:
        return QoSProfile(depth=MIN_VOLATILE_DEPTH)
    reliable = all(p.reliability == QosReliability.RELIABLE for p in profiles)
    latched = all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    depth = max(p.depth for p in profiles) or 10
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth if latched else max(depth, MIN_VOLATILE_DEPTH),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """'OLD:=NEW' pairs to a mapping of absolute topic names."""
    remaps: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            msg = f'--remap expects OLD:=NEW, got {item!r}'
            raise BagError(msg)
        remaps['/' + old.lstrip('/')] = '/' + new.lstrip('/')
    return remaps


def wire_layout(store: Typestore, msgtype: str) -> tuple[Any, ...] | None:
    """The field names and types of a message type, nested types expanded, constants left
    out: what its CDR bytes follow. None when the store lacks the type."""
    if msgtype not in store.fielddefs:
        return None
    return tuple((name, _field_layout(store, desc)) for name, desc in store.fielddefs[msgtype][1])


def _field_layout(store: Typestore, desc: Any) -> Any:
    """One field's type: a base type, a nested message's layout, an array or sequence of one."""
    kind, arg = desc
    if kind == Nodetype.NAME:
        return wire_layout(store, arg)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        inner, size = arg
        return (kind, _field_layout(store, inner), size)
    return arg


def _element_class(field_type: str) -> Any:
    """The class of a message sequence's items ('sequence<pkg/Name, 3>', 'pkg/Name[2]')."""
    name = field_type.removeprefix('sequence<').split(',')[0].split('[')[0].rstrip('>')
    package, _, short = name.partition('/')
    return message_class(f'{package}/msg/{short}')


def to_installed(value: Any, cls: Any) -> Any:
    """A message decoded with another distro's type store as an instance of the installed
    class: fields by name, nested ones alike; a field `value` lacks keeps its default."""
    msg = cls()
    for name, field_type in cls.get_fields_and_field_types().items():
        if not hasattr(value, name):
            continue
        item = getattr(value, name)
        current = getattr(msg, name)
        if hasattr(current, 'get_fields_and_field_types'):
            item = to_installed(item, type(current))
        elif '/' in field_type:  # a sequence or array of messages
            element = _element_class(field_type)
            item = [to_installed(v, element) for v in item]
        elif hasattr(item, 'tolist'):  # numpy arrays of rosbags; rclpy takes lists
            item = item.tolist()
        setattr(msg, name, item)
    return msg


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class BagPlayNode(Node):
    """Owns one publisher per played topic (and /clock); a worker thread does the timing."""

    def __init__(
        self,
        bag: BagReader,
        *,
        rate: float = 1.0,
        clock_hz: float = 0.0,
        topics: Sequence[str] = (),
        remaps: dict[str, str] | None = None,
        loop: bool = False,
        wait_for_subscribers: int = 0,
        start_delay_s: float = 0.0,
    ) -> None:
        """Create the publishers; call `start()` to begin playing."""
        super().__init__('bag_play')
        if rate <= 0:
            msg = f'--rate must be > 0, got {rate}'
            raise BagError(msg)
        self.bag = bag
        self.rate = rate
        self.clock_hz = clock_hz
        self.loop = loop
        self.wait_for_subscribers = wait_for_subscribers
        self.start_delay_s = start_delay_s
        self.published = 0
        self.done = threading.Event()
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='bag_play', daemon=True)
        remaps = remaps or {}
        wanted = ['/' + t.lstrip('/') for t in topics]
        if unknown := sorted(set(wanted) - set(bag.topics)):
            msg = f'bag {bag.path.name} has no topic(s) {unknown}; it has {sorted(bag.topics)}'
            raise BagError(msg)
        self.publishers_by_topic: dict[str, Any] = {}
        self._convert: dict[str, Any] = {}  # topic -> installed class its messages become
        installed = jazzy_typestore()
        for name, topic in sorted(bag.topics.items()):
            if wanted and name not in wanted:
                continue
            self._add_publisher(topic, remaps.get(name, name), installed)
        if not self.publishers_by_topic:
            msg = f'nothing to play from bag {bag.path.name}'
            raise BagError(msg)
        self.clock_pub = (
            self.create_publisher(Clock, '/clock', QoSProfile(depth=10)) if clock_hz > 0 else None
        )

    def _add_publisher(self, topic: BagTopic, out_name: str, installed: Typestore) -> None:
        if topic.skipped:
            self.get_logger().warning(f'not playing {topic.name}: {topic.skipped}')
            return
        try:
            cls = message_class(topic.msgtype)
        except BagError as err:
            self.get_logger().warning(f'not playing {topic.name}: {err}')
            return
        qos = publisher_qos(topic.qos)
        self.publishers_by_topic[topic.name] = self.create_publisher(cls, out_name, qos)
        theirs = wire_layout(self.bag.typestore, topic.msgtype)
        ours = wire_layout(installed, topic.msgtype)
        if theirs is not None and ours is not None and theirs != ours:
            self._convert[topic.name] = cls
            self.get_logger().info(
                f'{topic.name}: {topic.msgtype} of {self.bag.distro} differs from the installed '
                'one; converting each message (a field it lacks takes its default)')

    def start(self) -> None:
        """Begin playing in the worker thread."""
        self._thread.start()

    def stop(self) -> None:
        """Ask the worker to stop and wait for it."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _publish_clock(self, bag_ns: int) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=_stamp(bag_ns)))

    def _wait_for_subscribers(self) -> None:
        if self.wait_for_subscribers <= 0:
            return
        self.get_logger().info(
            f'waiting for {self.wait_for_subscribers} subscriber(s) on every played topic'
        )
        while not self._stop.is_set():
            if all(
                p.get_subscription_count() >= self.wait_for_subscribers
                for p in self.publishers_by_topic.values()
            ):
                # Discovery runs both ways: the publisher has matched the subscriber, the
                # subscriber may not yet have matched the publisher; played now, the first
                # messages would come late, in a burst, by reliable repair.
                self._stop.wait(MATCH_SETTLE_S)
                return
            time.sleep(0.02)

    def _sleep_until(self, wall_target: float, wall_start: float, bag_start: int) -> bool:
        """Sleep to `wall_target` (monotonic), publishing /clock at clock_hz; False if stopped."""
        period = 1.0 / self.clock_hz if self.clock_hz > 0 else 0.05
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= wall_target:
                return True
            if self.clock_hz > 0:
                self._publish_clock(bag_start + int((now - wall_start) * self.rate * 1e9))
            time.sleep(min(wall_target - now, period))
        return False

    def _play_once(self) -> bool:
        wall_start = time.monotonic()
        bag_start: int | None = None
        for message in self.bag.messages(list(self.publishers_by_topic)):
            if bag_start is None:
                bag_start = message.timestamp_ns
            target = wall_start + (message.timestamp_ns - bag_start) / 1e9 / self.rate
            if not self._sleep_until(target, wall_start, bag_start):
                return False
            self._publish_clock(message.timestamp_ns)
            cls = self._convert.get(message.topic)
            data = message.rawdata if cls is None else to_installed(
                self.bag.deserialize(message), cls)
            self.publishers_by_topic[message.topic].publish(data)
            self.published += 1
        return True

    def _run(self) -> None:
        try:
            self._wait_for_subscribers()
            if self.start_delay_s > 0:
                self._stop.wait(self.start_delay_s)
            while not self._stop.is_set():
                if not self._play_once() or not self.loop:
                    break
        except BagError as err:
            self.error = str(err)
        except Exception as err:  # a publish after shutdown (Ctrl-C) ends playback quietly
            if not self._stop.is_set() and rclpy.ok(context=self.context):
                self.error = f'{type(err).__name__}: {err}'
        finally:
            self.done.set()

    def wait_for_acks(self, timeout_s: float = ACK_WAIT_S) -> None:
        """Give reliable subscribers the chance to receive the last messages before exit."""
        deadline = time.monotonic() + timeout_s
        for pub in self.publishers_by_topic.values():
            left = max(0.0, deadline - time.monotonic())
            pub.wait_for_all_acked(Duration(seconds=left))

    def destroy_node(self) -> None:
        """Stop the worker, then the node."""
        self.stop()
        super().destroy_node()


def build_parser() -> argparse.ArgumentParser:
    """The command line of bag_play."""
    parser = argparse.ArgumentParser(prog='bag_play', description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=Path, help='rosbag2 folder (or its .db3/.mcap file)')
    parser.add_argument('-r', '--rate', type=float, default=1.0, help='speed factor (default 1)')
    parser.add_argument(
        '--clock',
        type=float,
        nargs='?',
        const=40.0,
        default=0.0,
        metavar='HZ',
        help='publish /clock from the bag times (at HZ between messages, 40)',
    )
    parser.add_argument('--topics', nargs='+', default=[], metavar='T', help='topics to play')
    parser.add_argument(
        '--remap',
        nargs='+',
        default=[],
        metavar='OLD:=NEW',
        help='publish a bag topic under another name',
    )
    parser.add_argument('-l', '--loop', action='store_true', help='play again and again')
    parser.add_argument(
        '--wait-for-subscribers',
        type=int,
        nargs='?',
        const=1,
        default=0,
        metavar='N',
        help='start once every topic has N subscribers (default 1)',
    )
    parser.add_argument(
        '-d',
        '--start-delay',
        type=float,
        default=0.0,
        metavar='S',
        help='seconds to wait before playing',
    )
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Play the bag once (or in a loop) and exit; SIGINT or SIGTERM stops it, exit 0."""
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    opts = build_parser().parse_args(own)
    try:
        bag = open_bag(opts.bag)
        remaps = parse_remaps(opts.remap)
    except BagError as err:
        print(f'bag_play: {err}', file=sys.stderr)
        return 1
    with StopSignals() as stop:
        init(ros_args)
        try:
            node = BagPlayNode(
                bag,
                rate=opts.rate,
                clock_hz=opts.clock,
                topics=opts.topics,
                remaps=remaps,
                loop=opts.loop,
                wait_for_subscribers=opts.wait_for_subscribers,
                start_delay_s=opts.start_delay,
            )
        except BagError as err:
            print(f'bag_play: {err}', file=sys.stderr)
            bag.close()
            rclpy.try_shutdown()
            return 1
        warn_unknown_overrides(node)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        interrupted = True  # until the spin says otherwise
        try:
            node.start()
            spin_until_stopped(executor, stop, done=node.done.is_set, poll_s=0.05)
            interrupted = stop.requested or not rclpy.ok()
            if not interrupted:
                node.wait_for_acks()
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True
        finally:
            node.stop()
            bag.close()
            code = _outcome(node, bag, opts.bag, interrupted)
            # the outcome is known and said before DDS teardown, which has a watchdog
            release('bag_play', executor, [node], code=code)
    return code


def _outcome(node: BagPlayNode, bag: BagReader, path: Path, interrupted: bool) -> int:
    """Say what was played and return the exit code: 1 on an error or a shortfall."""
    stopped = ' (stopped by a signal)' if interrupted else ''
    print(f'bag_play: published {node.published} message(s) from {path}{stopped}', flush=True)
    if node.error:
        print(f'bag_play: {node.error}', file=sys.stderr, flush=True)
        return 1
    if (short := bag.shortfall(list(node.publishers_by_topic))) and not interrupted:
        print(f'bag_play: {short}', file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
