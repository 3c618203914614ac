"""The interactive marker messages of the victim controls: built in both worlds, read back."""

from __future__ import annotations

import pytest

from msg_defs.types import RclpyTypes, RosbagsTypes, jazzy_typestore
from msg_defs.victim_markers import (
    MENU,
    STYLES,
    VictimCommand,
    build_marker_update,
    build_menu_feedback,
    build_victim_marker,
    marker_name,
    parse_feedback,
)

WORLDS = [RclpyTypes(), RosbagsTypes(jazzy_typestore())]


@pytest.mark.parametrize('T', WORLDS, ids=lambda t: t.world)
@pytest.mark.parametrize('state', sorted(STYLES))
def test_a_victim_marker_has_the_menu_a_shape_and_a_label(T, state: str) -> None:
    """victim_<id> at the node, a MENU control with the state's shape and colour and the
    label (id, state, confidence, support), entries 1-3 Confirm, Discard, Reset."""
    m = build_victim_marker(T, 5_000_000_000, 'map', node_id=7, position=(1.0, 2.0, 0.5),
                            state=state, confidence=0.876, support=3.14)
    assert m.name == 'victim_7' and m.header.frame_id == 'map' and m.header.stamp.sec == 5
    assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == (1.0, 2.0, 0.5)
    assert [(e.id, e.title) for e in m.menu_entries] == [(i, t) for i, (t, _) in MENU.items()]
    [control] = m.controls
    assert control.interaction_mode == 1 and control.always_visible  # MENU
    body, text = control.markers
    style = STYLES[state]
    assert body.type == getattr(T.Marker, style.shape)
    assert (body.color.r, body.color.g, body.color.b) == pytest.approx(style.colour[:3])
    assert text.text == f'victim 7: {state}\nconf 0.88 support 3.1'
    update = build_marker_update(T, '/mapper_node', 3, [m], ['victim_2'])
    assert (update.seq_num, update.type, update.erases) == (3, 1, ['victim_2'])


def test_the_rosbags_messages_serialise() -> None:
    """The rosbags world's update and feedback are complete messages (CDR round trip)."""
    store = jazzy_typestore()
    T = RosbagsTypes(store)
    m = build_victim_marker(T, 0, 'map', node_id=1, position=(0.0, 0.0, 0.0),
                            state='active', confidence=0.9, support=1.0)
    for msg, name in ((build_marker_update(T, 's', 1, [m], []),
                       'visualization_msgs/msg/InteractiveMarkerUpdate'),
                      (build_menu_feedback(T, 1, 'reset'),
                       'visualization_msgs/msg/InteractiveMarkerFeedback')):
        data = store.serialize_cdr(msg, name)
        assert store.serialize_cdr(store.deserialize_cdr(data, name), name) == data


@pytest.mark.parametrize('command', ['confirm', 'discard', 'reset'])
def test_feedback_round_trip(command: str) -> None:
    """The feedback csom victim sends is the command parse_feedback reads."""
    msg = build_menu_feedback(RclpyTypes(), 12, command, client_id='me')
    assert msg.client_id == 'me' and msg.marker_name == marker_name(12)
    assert parse_feedback(msg) == VictimCommand(12, command)


@pytest.mark.parametrize(('change', 'reason'), [
    ({'event_type': 1}, 'event type 1 is no menu selection'),
    ({'marker_name': 'victim_07'}, "marker 'victim_07' is no victim_<id>"),
    ({'marker_name': 'victim_-1'}, 'is no victim_<id>'),
    ({'marker_name': 'waypoint_3'}, 'is no victim_<id>'),
    ({'menu_entry_id': 0}, 'menu entry 0 of victim_3 is none of 1 Confirm, 2 Discard, 3 Reset'),
    ({'menu_entry_id': 4}, 'menu entry 4 of victim_3'),
])
def test_feedback_without_a_command_says_why(change: dict[str, object], reason: str) -> None:
    """Pose updates, other markers, entries that are not ours: no command, a reason."""
    msg = build_menu_feedback(RclpyTypes(), 3, 'confirm')
    for field, value in change.items():
        setattr(msg, field, value)
    got = parse_feedback(msg)
    assert isinstance(got, str) and reason in got


def test_bad_input_fails_fast() -> None:
    """An unknown command or state is a bug of the caller: ValueError naming the choices."""
    with pytest.raises(ValueError, match='use one of confirm, discard, reset'):
        build_menu_feedback(RclpyTypes(), 1, 'delete')
    with pytest.raises(ValueError, match='no marker style for victim state'):
        build_victim_marker(RclpyTypes(), 0, 'map', node_id=1, position=(0, 0, 0),
                            state='merged', confidence=1.0, support=1.0)
