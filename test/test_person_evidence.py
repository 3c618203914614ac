"""The person model's size evidence (msg_defs.person): each view of a size is weighed by its
expected error and its quality, the views near a place add up, and no single frame decides;
a victim node refuted or made inactive comes back on clear views, and only the operator's
discard is final."""

from __future__ import annotations

import math

import pytest

from csom_mapper.core.victims import VictimState
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs import builders, contract
from msg_defs.parsers import Detection
from msg_defs.person import DEFAULT_PERSON, NOT_A_PERSON, PersonModel, SizeMemory
from msg_defs.types import RosbagsTypes, jazzy_typestore

T = RosbagsTypes(jazzy_typestore())
COV3 = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)
#: The sim camera's focal length (px): 80 px across 60 degrees.
F = 40.0 / math.tan(math.radians(30.0))
OPTIONS = SessionOptions(pose_source='odometry', free_space_from='pose', reorder_window=0.0)
#: Where the object stands (m, map frame): the robot drives east along y = 0 towards it.
OBJECT_X = 4.0
MOUNT = contract.CAMERA_MOUNT[0]
#: A person seen clearly 1 m ahead (x, y, z in base_link, confidence, span, top).
CLEAR = (1.0 + MOUNT, 0.0, 0.1, 0.9, 0.18, 0.25)
#: A crate of the person's colour seen whole from 1 m: 0.45 m across, 0.4 m high.
WHOLE = (1.0 + MOUNT, 0.0, 0.1, 0.9, 0.45, 0.4)


def frame(session: MappingSession, k: int, point: tuple[float, ...]) -> None:
    """One camera frame of the robot on y = 0 facing east, `point[0]` m behind the object
    (so every view lands on it): pose, CameraInfo, the detection."""
    stamp = 1_000_000_000 + k * 100_000_000
    x = OBJECT_X - point[0]
    session.handle('odometry', builders.build_odometry(
        T, stamp, 'odom', 'base_link', x, 0.0, 0.0, COV3, 0.0, 0.0, (1e-4, 0, 0, 1e-4)))
    session.handle('camera_info', builders.build_camera_info(
        T, stamp, contract.CAMERA_FRAME, 80, 60, math.radians(60.0)))
    session.handle('detections', builders.build_detections(
        T, stamp, contract.BASE_FRAME, [point]))


def test_a_far_oblique_view_weighs_less_than_a_clear_close_one() -> None:
    """A span of 0.44 m seen 3 m off with confidence 0.2 at the image's edge is evidence
    against a person, but it counts less than one clear view 1 m ahead counts for one; the
    same span seen whole and close counts as much as the cap allows."""
    far = DEFAULT_PERSON.evidence(Detection(3.0, 1.2, 0.1, 0.2, 0.44, 0.25), 3.2, F, 1.0)
    close = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.18, 0.25), 1.0, F, 20.0)
    whole = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.44, 0.25), 1.0, F, 20.0)
    assert far.amount < 0.0 < close.amount and whole.amount == -DEFAULT_PERSON.evidence_cap
    assert abs(far.amount) < 0.1 * close.amount
    assert far.weight < 0.05 < 0.9 < close.weight == whole.weight
    # a person-sized view that touches the image's edge may be cut: it says nothing
    cut = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.18, 0.25), 1.0, F, 0.0)
    assert cut.amount == 0.0 and cut.weight == 0.0
    # smaller than a person is never evidence against one
    small = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.05, 0.1), 1.0, F, 20.0)
    assert small.amount > 0.0


def test_the_views_of_a_place_add_up_and_none_decides_alone() -> None:
    """A place's evidence is the sum of its views, bounded above by evidence_max; a view
    0.3 m away counts with it (within memory_radius), one 0.7 m from both does not."""
    memory = SizeMemory(0.5, DEFAULT_PERSON.evidence_max)
    close = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.18, 0.25), 1.0, F, 20.0)
    whole = DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 1.0, 0.44, 0.25), 1.0, F, 20.0)
    for _ in range(10):
        place = memory.add((0.0, 0.0), close)
    assert place == DEFAULT_PERSON.evidence_max and len(memory) == 1
    assert memory.add((0.3, 0.0), whole) > 0.0  # one whole view: not enough
    assert memory.add((1.0, 0.0), close) == close.amount  # another place
    assert memory.add((0.0, 0.3), whole) < 0.0  # two are
    alone = SizeMemory(0.0)
    assert alone.add((0.0, 0.0), whole) == whole.amount and len(alone) == 0


def test_far_oblique_too_wide_views_are_outweighed_by_clear_close_ones() -> None:
    """A person against a wall: ten far, oblique views whose span the wall widens (0.44 m,
    confidence 0.15, 2.5 m off) are refused and make no node; the clear views from 1 m that
    follow are taken from the first, and the node is active by the second."""
    session = MappingSession(options=OPTIONS)
    for k in range(10):
        frame(session, k, (2.5 + MOUNT, 0.0, 0.1, 0.15, 0.44, 0.25))
    assert session.som.shown_victims() == []
    assert session.rejections == {NOT_A_PERSON: 10}
    frame(session, 10, CLEAR)
    frame(session, 11, CLEAR)
    (v,) = session.som.shown_victims()
    assert session.som.victim(v).state is VictimState.ACTIVE
    assert session.rejections == {NOT_A_PERSON: 10}


def test_a_decoys_repeated_whole_views_still_refuse_it() -> None:
    """Six person-sized views of a crate end-on make an active node; its whole views (0.45 m
    x 0.4 m) then outweigh them (a place's sum for a person is bounded by evidence_max): the
    first is still taken, the second is refused and refutes the node (inactive, support 0),
    and the end-on views that come after are refused too."""
    session = MappingSession(options=OPTIONS)
    for k in range(6):
        frame(session, k, CLEAR)
    (v,) = session.som.shown_victims()
    som = session.som
    frame(session, 6, WHOLE)
    assert som.victim(v).state is VictimState.ACTIVE and not session.rejections
    frame(session, 7, WHOLE)
    record = som.victim(v)
    assert record.state is VictimState.INACTIVE and record.support == 0.0
    assert record.history[-1][2] == 'refuted'
    for k in range(8, 12):
        frame(session, k, WHOLE)
    for k in range(12, 20):
        frame(session, k, CLEAR)
    assert som.shown_victims() == [] and som.victim(v).state is VictimState.INACTIVE
    assert session.rejections == {NOT_A_PERSON: 5 + 8}


def test_a_refuted_node_revives_on_clear_views() -> None:
    """The node refuted above comes back when clear person-sized views keep coming: once
    they outweigh the whole views the detections count again, and the node is active."""
    session = MappingSession(options=OPTIONS)
    for k in range(6):
        frame(session, k, CLEAR)
    (v,) = session.som.shown_victims()
    for k in range(6, 12):
        frame(session, k, WHOLE)
    som = session.som
    assert som.victim(v).state is VictimState.INACTIVE
    k = 12
    while som.victim(v).state is not VictimState.ACTIVE:
        frame(session, k, CLEAR)
        k += 1
        assert k < 40, 'clear views revive the node'
    assert som.shown_victims() == [v]
    causes = [cause for _, _, cause in som.victim(v).history]
    assert causes[-3:] == ['refuted', 'detection', 'detection']


def test_discard_stays_final_and_reset_undoes_it() -> None:
    """An active node the operator discards stays discarded through clear views (they only
    add to its discarded area's total); reset gives it back to its evidence."""
    session = MappingSession(options=OPTIONS)
    for k in range(6):
        frame(session, k, CLEAR)
    (v,) = session.som.shown_victims()
    som = session.som
    assert som.victim_command(v, 'discard', stamp=2.0)
    for k in range(6, 12):
        frame(session, k, CLEAR)
    assert som.victim(v).state is VictimState.DISCARDED and som.shown_victims() == []
    assert som.victim_command(v, 'reset', stamp=3.0)
    assert som.victim(v).state is VictimState.ACTIVE and som.shown_victims() == [v]


def test_the_new_fields_are_checked() -> None:
    """The evidence fields are numbers >= 0."""
    for name in ('evidence_cap', 'evidence_max', 'edge_margin'):
        with pytest.raises(ValueError, match=name):
            PersonModel(**{name: -1.0})
