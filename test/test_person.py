"""The person model (msg_defs.person): detections larger than a person make no observation,
count as 'not_a_person' and leave the frame unseen there; smaller ones always pass."""

from __future__ import annotations

import math

import pytest

from csom_mapper.core.observation import CameraSighting, NodeClass, Observation
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.victims import VictimState, frames_to_inactive
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from csom_mapper.pipeline.settings import person_model, settings_of
from msg_defs import builders, contract
from msg_defs.assembler import AssemblerOptions, ObservationAssembler
from msg_defs.parsers import Detection
from msg_defs.person import DEFAULT_PERSON, NOT_A_PERSON, PersonModel
from msg_defs.types import RosbagsTypes, jazzy_typestore

T = RosbagsTypes(jazzy_typestore())
COV3 = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)
#: 1 m ahead of the camera (CAMERA_MOUNT is 0.11 m ahead of base_link, 0.08 m up).
AHEAD = 1.0 + contract.CAMERA_MOUNT[0]
#: The sim camera's focal length (px): 80 px across 60 degrees.
F = 40.0 / math.tan(math.radians(30.0))


def cloud(stamp_ns: int, *points: tuple[float, ...]) -> object:
    """A detection cloud of (x, y, z, confidence[, span, top]) points."""
    return builders.build_detections(T, stamp_ns, contract.BASE_FRAME, list(points))


def assembler(person: PersonModel | None = DEFAULT_PERSON) -> ObservationAssembler:
    """A projected-mode assembler with a pose at the origin, heading east, and the sim's
    CameraInfo."""
    a = ObservationAssembler(AssemblerOptions(pose_source='odometry', victim_mode='projected',
                                              free_space_from='pose', person=person))
    a.on_odometry(builders.build_odometry(T, 1, 'odom', 'base_link', 0.0, 0.0, 0.0, COV3,
                                          0.0, 0.0, (1e-4, 0, 0, 1e-4)))
    a.on_camera_info(builders.build_camera_info(T, 1, contract.CAMERA_FRAME, 80, 60,
                                                math.radians(60.0)))
    return a


def victims(result: object) -> list[Observation]:
    assert isinstance(result, list)
    return [o for o in result if isinstance(o, Observation) and o.kind is NodeClass.VICTIM]


def sighting(result: object) -> CameraSighting:
    assert isinstance(result, list)
    (s,) = [o for o in result if isinstance(o, CameraSighting)]
    return s


def test_the_settings_defaults_are_the_person_models() -> None:
    """person_model of the default settings is DEFAULT_PERSON; person_gate false is no gate."""
    defaults = {s.name: s.default for s in settings_of('session')}
    assert person_model(defaults) == DEFAULT_PERSON == PersonModel(0.2, 0.25, 0.05, 1.0)
    assert person_model({'person_gate': False}) is None
    assert person_model({'person_max_span': 2.0}) == PersonModel(2.0, 0.25, 0.05, 1.0)
    assert SessionOptions().person == DEFAULT_PERSON
    assert SessionOptions.from_settings({'person_gate': False}).person is None
    with pytest.raises(ValueError, match='max_span must be a number >= 0'):
        PersonModel(max_span=-1.0)


@pytest.mark.parametrize(('span', 'top', 'what'), [
    (0.5, 0.1, 'span 0.500 m > 0.2'),   # a slab lying across the view
    (0.2, 0.4, 'top 0.400 m > 0.25'),   # a drum taller than any person here
    (0.6, 0.6, 'span 0.600 m'),
])
def test_a_cloud_larger_than_a_person_is_refused_with_its_reason(
        span: float, top: float, what: str) -> None:
    """1 m ahead: beyond max + 0.05 m + one pixel (1.4 cm) the detection makes no VICTIM
    observation, is counted as not_a_person, and is not among the sighting's points."""
    a = assembler()
    out = a.on_detections(cloud(2, (AHEAD, 0.0, 0.12, 0.9, span, top)))
    assert victims(out) == []
    assert sighting(out).points == ()
    assert a.rejections.as_dict() == {NOT_A_PERSON: 1}
    refused = DEFAULT_PERSON.rejection(Detection(AHEAD, 0.0, 0.12, 0.9, span, top), 1.0, F)
    assert refused is not None and refused.reason == NOT_A_PERSON and what in refused.detail


@pytest.mark.parametrize(('span', 'top'), [
    (0.2, 0.25),     # the sim's person, whole
    (0.21, 0.26),    # within one pixel at 1 m (0.0144 m) of 0.2 / 0.25: pixel rounding
    (0.08, 0.12),    # partly hidden or cut by the image's edge: smaller, never refused
    (0.0, 0.0),
])
def test_a_person_sized_or_partial_cloud_passes(span: float, top: float) -> None:
    """Person-sized and smaller detections give their VICTIM observation and sighting point."""
    a = assembler()
    out = a.on_detections(cloud(2, (AHEAD, 0.0, 0.12, 0.9, span, top)))
    assert len(victims(out)) == 1 and len(sighting(out).points) == 1
    assert a.rejections.total == 0


def test_only_the_large_detection_of_a_cloud_is_dropped() -> None:
    """A cloud of a person and a crate: the person's observation and point stay."""
    a = assembler()
    out = a.on_detections(cloud(2, (AHEAD, 0.5, 0.12, 0.9, 0.18, 0.25),
                                (AHEAD, -0.5, 0.12, 0.9, 0.45, 0.4)))
    (person,) = victims(out)
    assert person.position[1] == pytest.approx(0.5, abs=1e-6)
    assert len(sighting(out).points) == 1 and a.rejections.count(NOT_A_PERSON) == 1


def test_the_pixel_tolerance_grows_with_range() -> None:
    """0.3 m across passes the one-view gate at 4 m (one pixel is 5.8 cm there), not at 1 m,
    and as evidence it weighs far less at 4 m than at 1 m (its expected error is larger);
    without a CameraInfo only the metric tolerance applies; person None and extent-less
    clouds pass."""
    far = (4.0 + contract.CAMERA_MOUNT[0], 0.0, 0.08, 0.9, 0.3, 0.2)
    near = (AHEAD, 0.0, 0.08, 0.9, 0.3, 0.2)
    assert DEFAULT_PERSON.rejection(Detection(*far), 4.0, F) is None
    assert DEFAULT_PERSON.rejection(Detection(*near), 1.0, F) is not None
    weak = DEFAULT_PERSON.evidence(Detection(*far), 4.0, F)
    strong = DEFAULT_PERSON.evidence(Detection(*near), 1.0, F)
    assert strong.amount < weak.amount < 0.0 and weak.excess < 0.5 < 1.0 < strong.excess
    a = assembler()
    assert victims(a.on_detections(cloud(3, near))) == []
    blind = ObservationAssembler(AssemblerOptions(pose_source='odometry',
                                                  victim_mode='projected',
                                                  free_space_from='pose'))
    blind.on_odometry(builders.build_odometry(T, 1, 'odom', 'base_link', 0.0, 0.0, 0.0, COV3,
                                          0.0, 0.0, (1e-4, 0, 0, 1e-4)))
    assert victims(blind.on_detections(cloud(2, far))) == []
    assert len(victims(assembler(None).on_detections(cloud(2, near)))) == 1
    assert len(victims(assembler().on_detections(cloud(2, near[:4])))) == 1  # no span, top


def test_a_partial_view_of_an_object_once_too_large_is_refused() -> None:
    """After a 0.45 m detection at (1.11, 0), a person-sized one 0.3 m from it is refused
    (the memory), one 0.8 m away is not; with memory_radius 0 both pass."""
    for radius, refused in ((0.5, 1), (0.0, 0)):
        a = assembler(PersonModel(memory_radius=radius))
        assert victims(a.on_detections(cloud(2, (AHEAD, 0.0, 0.1, 0.9, 0.45, 0.2)))) == []
        out = a.on_detections(cloud(3, (AHEAD, 0.3, 0.1, 0.9, 0.1, 0.2),
                                    (AHEAD, -0.8, 0.1, 0.9, 0.1, 0.2)))
        assert [round(o.position[1], 3) for o in victims(out)] == [0.3, -0.8][refused:]
        assert len(sighting(out).points) == 2 - refused
        assert a.rejections.count(NOT_A_PERSON) == 1 + refused


def _frame(session: MappingSession, k: int, point: tuple[float, ...] | None) -> None:
    """One camera frame of a robot standing at x = 1 m facing east: pose, CameraInfo, cloud."""
    stamp = 1_000_000_000 + k * 100_000_000
    session.handle('odometry', builders.build_odometry(
        T, stamp, 'odom', 'base_link', 1.0, 0.0, 0.0, COV3, 0.0, 0.0, (1e-4, 0, 0, 1e-4)))
    session.handle('camera_info', builders.build_camera_info(
        T, stamp, contract.CAMERA_FRAME, 80, 60, math.radians(60.0)))
    session.handle('detections', cloud(stamp, *([point] if point else [])))


OPTIONS = SessionOptions(pose_source='odometry', free_space_from='pose', reorder_window=0.0)
PERSON = (AHEAD, 0.0, 0.1, 0.9, 0.18, 0.25)
CRATE = (AHEAD, 0.0, 0.1, 0.9, 0.45, 0.4)


def _far_frame(session: MappingSession, k: int, point: tuple[float, ...]) -> None:
    """A frame like `_frame`'s, of a detection 2.5 m ahead: beyond victim_view_range (1.6
    m), so the view test never judges a node there."""
    _frame(session, k, (2.5 + contract.CAMERA_MOUNT[0], *point[1:]))


def test_a_node_seen_too_large_is_refuted_once_the_evidence_is_against() -> None:
    """Six person-sized detections (a crate seen end-on, say) make an active node; the frames
    in which the object measures 0.45 m x 0.4 m weigh against it, and at the second, which
    turns its place's evidence against a person (bounded above by evidence_max), it is
    inactive, support 0 (the refute rule), though the view test alone would need
    frames_to_inactive's 10 such frames. The same object 2.5 m off, beyond the view range:
    refuted at its second large frame too; without the refute rule it stays active for
    ever. Without the gate the close frames keep it active."""
    refute = ConstructiveSOM.refute
    cases = ((True, _frame, True), (True, _far_frame, True), (True, _far_frame, False),
             (False, _frame, True))
    for gate, frame, rule in cases:
        session = MappingSession(options=OPTIONS if gate else SessionOptions(
            pose_source='odometry', free_space_from='pose', reorder_window=0.0, person=None))
        if not rule:
            session.som.refute = lambda *args, **kw: ()  # type: ignore[method-assign]
        for k in range(6):
            frame(session, k, PERSON)
        som = session.som
        (v,) = som.shown_victims()
        assert frames_to_inactive(som.victim(v).support, som.params) == 10
        frame(session, 6, CRATE)
        assert som.victim(v).state is VictimState.ACTIVE, (gate, frame, rule)
        frame(session, 7, CRATE)
        record = som.victim(v)
        if gate and rule:
            assert record.state is VictimState.INACTIVE and record.support == 0.0
            assert record.history[-1][2] == 'refuted'
        else:
            for k in range(12, 40):
                frame(session, k, CRATE)
            assert som.victim(v).state is VictimState.ACTIVE, (gate, frame, rule)
    assert ConstructiveSOM.refute is refute


def test_an_object_always_too_large_makes_no_node() -> None:
    """Thirty frames of the crate: no victim node at all, thirty rejections."""
    session = MappingSession(options=OPTIONS)
    for k in range(30):
        _frame(session, k, CRATE)
    assert [n for n in session.som.nodes if n.kind is NodeClass.VICTIM] == []
    assert session.rejections == {NOT_A_PERSON: 30}
