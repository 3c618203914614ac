"""What the project relies on in rclpy and rosbags beyond their documented use still holds.

The private reaches (the subscription take, a node's parameter overrides) live in
csom_mapper/ros/rclpy_compat.py and csom_mapper/bags/rosbags_compat.py; the parameter
helper (node_params) uses public rclpy but relies on the exception it raises for a mistyped
override. Each test here fails loudly when the library changes underneath, on a real node
in a private Context or a real written bag.
"""

from __future__ import annotations

import inspect
import sqlite3
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML
from std_msgs.msg import String

from csom_mapper.bags.writer import BagWriter
from csom_mapper.ros.node_params import declare_parameter
from csom_mapper.ros.rclpy_compat import override_names, take_queued

pytestmark = pytest.mark.ros

STORE = get_typestore(Stores.ROS2_JAZZY)
QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def context() -> Iterator[Context]:
    """A private rclpy Context, shut down after the test."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context: Context, *ros_args: str) -> Node:
    return Node('compat_test', context=context,
                cli_args=['--ros-args', *ros_args] if ros_args else None)


def _until(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Poll (no executor: the DDS threads fill the queue) until the condition holds."""
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


# ------------------------------------------------------------- rclpy: take


def test_subscription_exposes_the_take_the_executor_uses() -> None:
    """rclpy.Subscription still has the `handle` and `raw` that rclpy's executor takes with."""
    assert isinstance(inspect.getattr_static(Subscription, 'handle'), property)
    params = inspect.signature(Subscription.__init__).parameters
    assert 'raw' in params and 'msg_type' in params


@pytest.mark.parametrize('raw', [False, True])
def test_take_queued_takes_the_backlog_without_an_executor(context: Context, raw: bool) -> None:
    """take_queued returns what is queued, oldest first, at most `limit`, then nothing."""
    node = _node(context)
    try:
        sub = node.create_subscription(String, 'compat_take', lambda _: None, QOS, raw=raw)
        pub = node.create_publisher(String, 'compat_take', QOS)
        assert _until(lambda: pub.get_subscription_count() == 1), 'no match'
        for i in range(5):
            pub.publish(String(data=f'm{i}'))
        got: list[str] = []

        def take(limit: int) -> list[str]:
            taken = list(take_queued(sub, limit))
            if raw:
                assert all(isinstance(m, bytes) for m in taken)
                return [deserialize_message(m, String).data for m in taken]
            assert all(isinstance(m, String) for m in taken)
            return [m.data for m in taken]

        got += take(2)
        assert len(got) <= 2

        def all_taken() -> bool:
            got.extend(take(10))
            return len(got) >= 5

        assert _until(all_taken), got
        assert got == [f'm{i}' for i in range(5)]
        assert take(10) == []
    finally:
        node.destroy_node()


# ------------------------------------------------------ rclpy: parameters


@pytest.mark.parametrize(('override', 'default'), [
    ('rate:=1', 2.0),
    ('rate:=1', Parameter.Type.DOUBLE),
])
def test_an_integer_override_of_a_float_parameter_becomes_a_double(
        context: Context, override: str, default: object) -> None:
    """`-p rate:=1` declares rate = 1.0, read-only and typed double as described."""
    node = _node(context, '-p', override)
    try:
        param = declare_parameter(node, 'rate', default, ParameterDescriptor(read_only=True))
        assert (param.type_, param.value) == (Parameter.Type.DOUBLE, 1.0)
        described = node.describe_parameter('rate')
        assert described.type == Parameter.Type.DOUBLE.value and described.read_only
        assert not described.dynamic_typing
    finally:
        node.destroy_node()


def test_rclpy_still_refuses_an_integer_for_a_float(context: Context) -> None:
    """declare_parameter relies on rclpy raising InvalidParameterTypeException for it."""
    node = _node(context, '-p', 'rate:=1')
    try:
        with pytest.raises(InvalidParameterTypeException, match='rate'):
            node.declare_parameter('rate', 2.0)
        assert not node.has_parameter('rate')
    finally:
        node.destroy_node()


def test_other_overrides_and_defaults_behave_as_rclpy_declares_them(context: Context) -> None:
    """No override: the default; a string for a float or an integer out of range: rclpy's error."""
    node = _node(context, '-p', 'name:=abc', '-p', 'big:=7', '-p', 'count:=3')
    limited = ParameterDescriptor(floating_point_range=[
        FloatingPointRange(from_value=0.0, to_value=5.0, step=0.0)])
    try:
        assert declare_parameter(node, 'rate', 2.0, ParameterDescriptor()).value == 2.0
        assert declare_parameter(node, 'knob', Parameter.Type.DOUBLE,
                                 ParameterDescriptor()).value is None
        assert declare_parameter(node, 'count', 1, ParameterDescriptor()).value == 3
        with pytest.raises(InvalidParameterTypeException, match="'name' to 'abc'"):
            declare_parameter(node, 'name', 2.0, ParameterDescriptor())
        with pytest.raises(InvalidParameterValueException, match='out of range'):
            declare_parameter(node, 'big', 2.0, limited)
        assert not node.has_parameter('name') and not node.has_parameter('big')
    finally:
        node.destroy_node()


def test_override_names_lists_every_override_of_this_node(context: Context,
                                                          tmp_path: Path) -> None:
    """-p and a params file's keys for this node (wildcard or its name), declared or not;
    another node's section is not this node's."""
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    from_file: 1\n'
                      'compat_test:\n  ros__parameters:\n    by_name: 2\n'
                      'other_node:\n  ros__parameters:\n    not_mine: 3\n')
    node = _node(context, '-p', 'given:=1.5', '--params-file', str(params))
    try:
        node.declare_parameter('given', 0.0)
        assert set(override_names(node)) == {'given', 'from_file', 'by_name'}
    finally:
        node.destroy_node()


# ------------------------------------------------------------- rosbags


@pytest.mark.parametrize('plugin', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_rosbags_storage_close_is_what_rosbags_compat_wraps(tmp_path: Path,
                                                            plugin: StoragePlugin) -> None:
    """An open Writer has a storage with close(version, metadata); sqlite3 has its cursor."""
    writer = Writer(tmp_path / 'bag', version=9, storage_plugin=plugin)
    writer.open()
    assert writer.storage is not None
    assert list(inspect.signature(writer.storage.close).parameters) == ['version', 'metadata']
    if plugin == StoragePlugin.SQLITE3:
        assert isinstance(writer.storage.cursor, sqlite3.Cursor)  # type: ignore[attr-defined]
    writer.close()


@pytest.mark.parametrize('plugin', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_rosbags_alone_still_names_itself_as_the_distro(tmp_path: Path,
                                                        plugin: StoragePlugin) -> None:
    """Plain rosbags writes ros_distro 'rosbags'; once it does not, look for its new option."""
    with Writer(tmp_path / 'bag', version=9, storage_plugin=plugin):
        pass
    meta = YAML(typ='safe').load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['ros_distro'] == 'rosbags'
    assert b'ros_distro: rosbags' in _storage_file(tmp_path / 'bag').read_bytes()


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_written_bag_names_jazzy_everywhere(tmp_path: Path, storage: str) -> None:
    """metadata.yaml, the metadata stored in the file and the sqlite3 schema table say jazzy."""
    msg = STORE.serialize_cdr(STORE.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String')
    with BagWriter(tmp_path / 'bag', storage=storage) as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
        bag.write('/x', 1, msg)
    meta = YAML(typ='safe').load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['ros_distro'] == 'jazzy'
    data = _storage_file(tmp_path / 'bag').read_bytes()
    assert b'ros_distro: jazzy' in data and b'ros_distro: rosbags' not in data
    if storage == 'sqlite3':
        con = sqlite3.connect(_storage_file(tmp_path / 'bag'))
        try:
            assert con.execute('SELECT ros_distro FROM schema').fetchall() == [('jazzy',)]
            (stored,) = con.execute('SELECT metadata FROM metadata').fetchone()
        finally:
            con.close()
        assert YAML(typ='safe').load(stored)['ros_distro'] == 'jazzy'
