"""Bags carry our interface packages' messages: csom_mapper/bags' type stores know them, with
the type hashes ROS's generators give, and rclpy's serialization reads back what rosbags wrote.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from csom_mapper.bags.reader import open_bag, typestore_for_distro
from csom_mapper.bags.writer import BagWriter
from msg_defs.interface_defs import interface_types


def _generated_hash(name: str) -> str:
    package, _, msg = name.split('/')
    doc = json.loads((Path(sys.prefix) / 'share' / package / 'msg' / f'{msg}.json').read_text())
    return {h['type_name']: h['hash_string'] for h in doc['type_hashes']}[name]


@pytest.mark.parametrize('name', sorted(interface_types()))
def test_the_store_hashes_each_message_as_ros_does(name: str) -> None:
    _, store = typestore_for_distro('jazzy')
    assert store.hash_rihs01(name) == _generated_hash(name)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_of_the_typed_graph_and_tf_reads_back(tmp_path: Path, storage: str) -> None:
    """rclpy serializes (as a recorder takes them off DDS), our writer records, our reader and
    rclpy read back the same messages."""
    from csom_msgs.msg import Graph, GraphEdge, GraphNode
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    graph = Graph(nodes=[GraphNode(id=0, fixed=True), GraphNode(id=4, kind=1, victim_state=2,
                                                                confidence=0.75)],
                  edges=[GraphEdge(a=0, b=4, evidence=3, trusted=True)], has_datum=True)
    graph.header.frame_id = 'map'
    graph.datum_latitude = 47.5
    tf = TFMessage(transforms=[TransformStamped(child_frame_id='odom')])
    tf.transforms[0].header.frame_id = 'map'
    tf.transforms[0].transform.translation.x = 1.25
    with BagWriter(tmp_path / 'bag', storage=storage) as bag:
        bag.add_topic('/csom/map/graph', 'csom_msgs/msg/Graph')
        bag.add_topic('/tf', 'tf2_msgs/msg/TFMessage')
        bag.write('/csom/map/graph', 10, serialize_message(graph))
        bag.write('/tf', 20, serialize_message(tf))
    with open_bag(tmp_path / 'bag') as reader:
        got = list(reader.messages())
        decoded = [reader.deserialize(m) for m in got]
    assert [m.topic for m in got] == ['/csom/map/graph', '/tf']
    assert deserialize_message(bytes(got[0].rawdata), Graph) == graph
    assert deserialize_message(bytes(got[1].rawdata), TFMessage) == tf
    assert [n.id for n in decoded[0].nodes] == [0, 4] and decoded[0].edges[0].evidence == 3
    assert decoded[1].transforms[0].transform.translation.x == 1.25
