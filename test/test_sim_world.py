"""World generator, world files and ground truth of sim_bridge."""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from sim_bridge import ground_truth
from sim_bridge.errors import WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world import (
    Box,
    Decoy,
    Victim,
    WorldSpec,
    generate_world,
    load_world,
    plan_tour,
    save_world,
    validate_world,
    world_from_dict,
    world_to_dict,
)

CRATE = Decoy('box', (0.0, 0.6, 0.1), (0.1, 0.15, 0.1), 0.3)
SLAB = Decoy('box', (2.0, -0.6, 0.1012), (0.25, 0.15, 0.02), 1.0, 0.6)  # centre z: on the floor
DRUM = Decoy('cylinder', (2.5, 0.5, 0.2), (0.18, 0.18, 0.2))


def room(**changes: object) -> WorldSpec:
    """A 4 m x 2 m walled room with a short inner wall at x = 1 and a victim behind it."""
    t, h = 0.05, 0.2
    walls = (
        Box((1.0, -1.0 + t, h), (2.0, t, h)), Box((1.0, 1.0 - t, h), (2.0, t, h)),
        Box((-1.0 + t, 0.0, h), (t, 1.0, h)), Box((3.0 - t, 0.0, h), (t, 1.0, h)),
        Box((1.0, 0.0, h), (t, 0.5, h)),
    )
    spec = WorldSpec(name='room', bounds=(-1.0, -1.0, 3.0, 1.0), cell_size=1.0,
                     entrance=(0.0, 0.0), walls=walls, victims=(Victim(1.6, 0.0),))
    return replace(spec, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize('seed', [0, 7])
def test_generated_world_every_cell_reachable(seed: int) -> None:
    """Every maze cell and victim of a generated world is reachable from the entrance."""
    spec = generate_world(seed, (6, 5), n_victims=3, with_path=False)
    assert len(spec.victims) == 3
    assert spec.rubble, 'some rubble is expected'
    gt = GroundTruth(spec, resolution=0.02)
    # Rubble never narrows a passage below the robot's width (plus the generator's margin).
    reach = gt.reachable_mask(spec.entrance, inflate=spec.robot_radius + 0.07)
    cs = spec.cell_size
    for i in range(6):
        for j in range(5):
            assert gt.region_reachable(reach, (i - 0.4) * cs, (j - 0.4) * cs,
                                       (i + 0.4) * cs, (j + 0.4) * cs), (i, j)
    for v in spec.victims:
        assert gt.victim_reachable(reach, v, spec.robot_radius)
        assert math.isfinite(gt.shortest_path_length(spec.entrance, (v.x, v.y)))


def test_generator_is_deterministic() -> None:
    """The same seed gives the same world; another seed another one."""
    a = generate_world(3, (4, 4), n_victims=2, with_path=False)
    assert a == generate_world(3, (4, 4), n_victims=2, with_path=False)
    assert a != generate_world(4, (4, 4), n_victims=2, with_path=False)


def test_world_file_round_trip(tmp_path: Path) -> None:
    """save_world then load_world gives an equal spec, and saving again the same text."""
    spec = generate_world(5, (4, 4), n_victims=2)
    p = save_world(spec, tmp_path / 'w.yaml')
    back = load_world(p)
    assert back == spec
    p2 = save_world(back, tmp_path / 'w2.yaml')
    assert p.read_text() == p2.read_text()


def test_paper_world() -> None:
    """paper.yaml: five victims, a path from the entrance that keeps robot clearance."""
    spec = load_world('paper')
    assert len(spec.victims) == 5
    assert spec.path[0] == spec.entrance == (0.0, 0.0)
    gt = GroundTruth(spec)
    for a, b in zip(spec.path, spec.path[1:], strict=False):
        assert not gt.segment_crosses_obstacle(a, b, inflate=spec.robot_radius, victims=True)
    # The route passes within camera view of every victim.
    for v in spec.victims:
        assert min(math.dist((v.x, v.y), p) for p in spec.path) < 0.6


def test_decoys_world_file() -> None:
    """decoys.yaml (the decoys scenario's seed 0): 5 persons and 5 decoys, boxes and drums,
    each decoy passed within camera distance by the path."""
    spec = load_world('decoys')
    assert (len(spec.victims), len(spec.decoys)) == (5, 5)
    assert {d.shape for d in spec.decoys} == {'box', 'cylinder'}
    for d in spec.decoys:
        assert min(math.dist(d.center[:2], p) for p in spec.path) < 1.3


def _write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / 'bad.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


def test_reject_missing_field(tmp_path: Path) -> None:
    """A world file without victims names the missing field."""
    d = world_to_dict(room())
    del d['victims']
    with pytest.raises(WorldError, match="missing field 'victims'"):
        load_world(_write(tmp_path, d))
    d = world_to_dict(room())
    del d['walls'][2]['half_extents']
    with pytest.raises(WorldError, match=r"walls\[2\]: missing field 'half_extents'"):
        world_from_dict(d)


def test_reject_entrance_overlap() -> None:
    """An entrance on top of a wall is rejected, naming the wall."""
    with pytest.raises(WorldError, match=r'entrance .* overlaps wall 4'):
        validate_world(room(entrance=(1.05, 0.0)))


def test_reject_victim_in_wall() -> None:
    """A victim inside a wall is rejected."""
    with pytest.raises(WorldError, match=r'victim 0 at \(1.0, 0.3\) is inside wall 4'):
        validate_world(room(victims=(Victim(1.0, 0.3),)))


def test_reject_unreachable_victim() -> None:
    """A victim walled off from the entrance is rejected."""
    spec = room()
    barrier = Box((2.0, 0.0, 0.2), (0.05, 1.0, 0.2))
    with pytest.raises(WorldError, match=r'victim 0 at \(2.5, 0.0\) is unreachable'):
        validate_world(replace(spec, walls=(*spec.walls, barrier), victims=(Victim(2.5, 0.0),)))


def test_reject_path_through_wall() -> None:
    """A scripted path through a wall is rejected."""
    with pytest.raises(WorldError, match=r'path segment 0 .* wall 4'):
        validate_world(room(path=((0.0, 0.0), (2.0, 0.0))))


def test_reject_bad_number_and_format() -> None:
    """Non-numbers and foreign files get messages that say so."""
    d = world_to_dict(room())
    d['cell_size'] = 'big'
    with pytest.raises(WorldError, match='cell_size must be a finite number'):
        world_from_dict(d)
    with pytest.raises(WorldError, match='not a world file'):
        world_from_dict({**world_to_dict(room()), 'format': 'other'})


def test_ground_truth_geometry() -> None:
    """Occupancy, clearance, segment test and shortest path on the room."""
    spec = room()
    gt = GroundTruth(spec, resolution=0.02)
    assert gt.occupancy[gt.cell_of(1.0, 0.0)]
    assert not gt.occupancy[gt.cell_of(0.0, 0.0)]
    assert gt.clearance(0.0, 0.0) == pytest.approx(0.9)  # left wall face at x = -0.9
    assert gt.segment_crosses_obstacle((0.0, 0.0), (2.0, 0.0))
    assert not gt.segment_crosses_obstacle((0.0, 0.7), (2.0, 0.7))
    assert gt.segment_crosses_obstacle((0.0, 0.58), (2.0, 0.58), inflate=0.1)
    # Around the inner wall's end, keeping the robot radius (0.1 m) from it: two diagonals
    # to the inflated corners and the 0.3 m across (rounded corners make it a bit shorter).
    length = gt.shortest_path_length((0.5, 0.0), (1.5, 0.0))
    assert length == pytest.approx(2 * math.hypot(0.35, 0.6) + 0.3, abs=0.04)
    assert gt.shortest_path_length((0.5, 0.0), (0.5, 0.5)) == pytest.approx(0.5, abs=0.03)


# Regressions: inputs the fuzz tests (test_fuzz_world.py) found; each raised something other
# than WorldError, or asked for hundreds of GiB, before the loader was fixed.
@pytest.mark.parametrize(('change', 'match'), [
    ({'cell_size': 10**400}, 'cell_size must be a finite number'),  # OverflowError
    ({'bounds': [-1e6, -1e6, 1e6, 1e6]}, 'bounds .* are too large'),  # MemoryError, 373 GiB
    ({'bounds': [-1e308, -0.5, 1e308, 7.5]}, r'bounds\[0\] must be a finite number'),
    ({'entrance': [1e308, 0.0]}, r'entrance\[0\] must be a finite number'),
], ids=['10e400', 'bounds-1e6', 'bounds-1e308', 'entrance-1e308'])
def test_fuzz_found_numbers_raise_world_error(change: dict[str, object], match: str) -> None:
    """Each value the fuzzing found is a WorldError saying what is wrong, at once."""
    with pytest.raises(WorldError, match=match):
        world_from_dict({**world_to_dict(room()), **change})


def test_fuzz_found_a_box_beyond_float_cells() -> None:
    """A wall centred at 1e308 m (OverflowError in the ground truth): WorldError."""
    d = world_to_dict(room())
    d['walls'][0]['center'] = [1e308, 0.0, 0.1]
    with pytest.raises(WorldError, match=r'walls\[0\].center\[0\] must be a finite number'):
        world_from_dict(d)


@pytest.mark.parametrize(('data', 'match'), [
    (b'[' * 100_000, 'nested too deeply'),  # RecursionError in PyYAML
    (b'format: csom_world\n\xff\xfe\n', 'cannot read world file'),  # UnicodeDecodeError
], ids=['nested', 'not-utf8'])
def test_fuzz_found_files_raise_world_error(tmp_path: Path, data: bytes, match: str) -> None:
    """A world file PyYAML cannot take, or that is not text: WorldError."""
    path = tmp_path / 'world.yaml'
    path.write_bytes(data)
    with pytest.raises(WorldError, match=match):
        load_world(path)


@pytest.mark.parametrize('side', [1.0, -1.0])
def test_a_victim_is_reached_from_the_side_the_path_comes_from(side: float) -> None:
    """A victim 0.7 m away in the open, from either side: 0.7 m to its centre, never a detour
    round it to whichever free cell of its ring the distance transform happens to name."""
    spec = room(victims=(Victim(0.0, 0.0),))
    gt = GroundTruth(spec, resolution=0.02)
    start = (0.0, 0.7 * side)
    assert gt.shortest_path_length(start, (0.0, 0.0)) == pytest.approx(0.7, abs=0.01)
    path = gt.shortest_path(start, (0.0, 0.0))
    assert all(y * side >= 0.0 for _, y in path)  # never past the victim


def test_world_file_decoys_round_trip(tmp_path: Path) -> None:
    """A box, a slab and a drum: written as decoys entries (radius and height for a
    cylinder), read back equal; a world without decoys writes no decoys key."""
    spec = room(decoys=(CRATE, SLAB, DRUM))
    validate_world(spec)
    back = load_world(save_world(spec, tmp_path / 'd.yaml'))
    assert back == spec and back.decoys == (CRATE, SLAB, DRUM)
    entries = yaml.safe_load((tmp_path / 'd.yaml').read_text())['decoys']
    assert entries[2] == {'shape': 'cylinder', 'center': [2.5, 0.5, 0.2], 'radius': 0.18,
                          'height': 0.4}
    assert entries[1]['tilt'] == 0.6 and entries[1]['half_extents'] == [0.25, 0.15, 0.02]
    assert 'decoys' not in world_to_dict(room())


@pytest.mark.parametrize(('entry', 'message'), [
    ({'shape': 'person', 'center': [0, 0.6, 0.1]},
     r'decoys\[0\]\.shape must be one of box, cylinder'),
    ({'shape': 'box', 'half_extents': [0.1, 0.1, 0.1]}, r"decoys\[0\]: missing field 'center'"),
    ({'shape': 'cylinder', 'center': [0, 0.6, 0.1], 'raduis': 0.1, 'height': 0.2},
     r"decoys\[0\]: unknown field 'raduis' for a cylinder decoy"),
    ({'shape': 'cylinder', 'center': [0, 0.6, 0.1], 'half_extents': [0.1, 0.1, 0.1]},
     r"unknown field 'half_extents' for a cylinder"),
    ({'shape': 'box', 'center': [0, 0.6, 0.1], 'half_extents': [0.1, 'x', 0.1]},
     r'decoys\[0\]\.half_extents\[1\] must be a finite number'),
    ({'shape': 'cylinder', 'center': [0, 0.6, 0.1], 'radius': -0.1, 'height': 0.2},
     r'decoy 0 has non-positive sizes'),
    ({'shape': 'box', 'center': [1.0, 0.3, 0.1], 'half_extents': [0.1, 0.1, 0.1]},
     r'decoy 0 at \(1.0, 0.3\) overlaps wall 4'),
    ({'shape': 'cylinder', 'center': [1.6, 0.1, 0.1], 'radius': 0.1, 'height': 0.2},
     r'decoy 0 at \(1.6, 0.1\) overlaps victim 0'),
    ({'shape': 'box', 'center': [0, 0.6, 0.0], 'half_extents': [0.1, 0.1, 0.1]},
     r'does not stand on the floor: its lowest point is at z = -0.100'),
    ({'shape': 'box', 'center': [5.0, 0.0, 0.1], 'half_extents': [0.1, 0.1, 0.1]},
     r'decoy 0 at \(5.0, 0.0\) is outside the bounds'),
    ({'shape': 'box', 'center': [0.05, 0.0, 0.1], 'half_extents': [0.05, 0.05, 0.1]},
     r'entrance \(0.0, 0.0\) overlaps decoy 0'),
])
def test_world_file_refuses_bad_decoys(tmp_path: Path, entry: dict, message: str) -> None:
    """Each bad decoy entry is refused with a message naming the entry and the problem."""
    with pytest.raises(WorldError, match=message):
        load_world(_write(tmp_path, {**world_to_dict(room()), 'decoys': [entry]}))


def test_generated_decoys_are_deterministic_and_leave_the_world_as_it_was() -> None:
    """n_decoys: the same seed gives the same decoys; maze, victims and rubble are those of
    the world without decoys, which has none (and so is the world it always was)."""
    plain = generate_world(3, (6, 6), n_victims=2, with_path=False)
    a = generate_world(3, (6, 6), n_victims=2, n_decoys=2, with_path=False)
    assert a == generate_world(3, (6, 6), n_victims=2, n_decoys=2, with_path=False)
    assert plain.decoys == () and len(a.decoys) == 2
    assert replace(a, decoys=(), description=plain.description) == plain
    assert a.decoys != generate_world(4, (6, 6), n_victims=2, n_decoys=2, with_path=False).decoys
    gt = GroundTruth(a)
    for k, d in enumerate(a.decoys):
        assert min(math.dist(d.center[:2], (v.x, v.y)) for v in a.victims) >= 1.0
        assert gt.decoy_overlap(k) is None
    with pytest.raises(WorldError, match='decoys do not fit'):
        generate_world(3, (2, 2), n_victims=1, n_decoys=1)


def test_a_world_without_decoys_is_the_world_of_before() -> None:
    """generate_world(0, (6, 6), 3 victims) writes the very file it wrote before decoys
    existed (its digest, taken then): the eval's figures stand on these worlds."""
    spec = generate_world(0, (6, 6), n_victims=3)
    text = yaml.safe_dump(world_to_dict(spec), sort_keys=False)
    digest = hashlib.sha256(text.encode()).hexdigest()
    assert digest == '550be71cb250fce11db6f23f7298203fecbfe583c71191d1760ccf596434a525'


def test_ground_truth_marks_decoys() -> None:
    """Decoys are obstacles for the robot but neither victims nor walls, named 'decoy k'."""
    gt = GroundTruth(room(decoys=(CRATE, DRUM)))
    assert gt.decoys == (CRATE, DRUM) and len(gt.victims) == 1
    assert gt.decoy_distance(2.5, 0.5) == 0.0  # inside the drum
    assert gt.decoy_distance(2.5, 0.0) == pytest.approx(0.5 - 0.18)
    assert gt.decoy_distance(1.6, 0.0) > 0.3  # the victim is not a decoy
    assert gt.nearest_obstacle(2.5, 0.45) == ('decoy 1', pytest.approx(-0.13))
    assert gt.occupancy[gt.cell_of(0.0, 0.6)]
    assert not gt.inside_obstacle((0.0, 0.6))  # a victim node may sit on what it saw
    assert gt.segment_obstacle((2.0, 0.5), (2.8, 0.5), victims=True) == 'decoy 1'
    assert gt.segment_obstacle((2.0, 0.5), (2.8, 0.5)) is None
    assert GroundTruth(room()).decoy_distance(0.0, 0.0) == math.inf
    swapped = GroundTruth(room(decoys=(DRUM, CRATE))).decoy_distances(2.5, 0.5)
    assert swapped[0] == 0.0 and swapped[1] > 2.0  # by decoy index, whatever the shapes


def test_kept_searches_give_the_tour_and_the_lengths_of_fresh_ones(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """GroundTruth keeps its last searches from a start (SEARCHES_KEPT): a tour and the
    entrance's lengths to the victims come out the same, to the bit, as with none kept."""
    spec = generate_world(3, size=(6, 6))
    kept = GroundTruth(spec)
    ends = [(v.x, v.y) for v in spec.victims]
    lengths = [kept.shortest_path_length(spec.entrance, e) for e in ends]
    assert len(kept._searches) == 1  # one search from the entrance served every victim
    tour = plan_tour(spec)
    monkeypatch.setattr(ground_truth, 'SEARCHES_KEPT', 0)
    fresh = GroundTruth(spec)
    assert [fresh.shortest_path_length(spec.entrance, e) for e in ends] == lengths
    assert not fresh._searches
    assert plan_tour(spec) == tour
