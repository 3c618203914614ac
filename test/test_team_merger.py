"""The incremental team merge (csom_mapper.core.team_merge.TeamMerger, the base's merge): after
every change of a robot's map it gives the team map merge_maps gives of the same maps, to the
bit, with the operator's decisions laid over both; on a real run's maps, changing robot by
robot as a base's mirrors do."""

from __future__ import annotations

from collections.abc import Sequence

from team_runs import paper_snapshots

from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState
from csom_mapper.core.team_decisions import TeamDecisions
from csom_mapper.core.team_merge import (
    EvidenceCache,
    RobotMap,
    TeamMap,
    TeamMerger,
    merge_maps,
    shown_victims,
)
from csom_mapper.formats.mapfile import encode_map, map_to_dict

ORDER = ('alpha', 'charlie', 'bravo', 'delta', 'sweeper')


def _bytes(state: MapState) -> bytes:
    return encode_map(map_to_dict(state))


def _east(state: MapState, metres: float) -> MapState:
    """`state` with its datum `metres` east (its map that much further west in the team's)."""
    if state.datum is None:
        return state
    lat, lon, alt = EnuFrame(*state.datum).to_geodetic(-metres, 0.0, 0.0)
    return state._replace(datum=(lat, lon, alt))


def _swept_over(state: MapState) -> MapState:
    """`state` with every cell around its own obstacle cells swept: each wall it saw is free
    space now, so wall tests other robots' merges asked there answer otherwise."""
    cells = {(i + di, j + dj) for i, j, _ in state.obstacles for di in (-1, 0, 1)
             for dj in (-1, 0, 1)}
    return state._replace(swept=tuple(sorted(cells | set(state.swept))))


def _same(got: TeamMap, want: TeamMap, *, encoded: bool) -> None:
    """The same team map: equal, and (`encoded`) the same map file bytes (floats to the bit)."""
    assert got.state == want.state
    if encoded:
        assert _bytes(got.state) == _bytes(want.state)
    assert (got.node_map, got.sightings, got.offsets, got.refused) == \
        (want.node_map, want.sightings, want.offsets, want.refused)


def _maps(robots: dict[str, MapState]) -> list[RobotMap]:
    return [RobotMap(r, robots[r]) for r in ORDER if r in robots]


def _commanded(state: MapState, commands: Sequence[tuple[int, str]]) -> MapState:
    """The robot's map after it carried out the base's commands (a map that takes them)."""
    som = ConstructiveSOM.from_state(state)
    for node, command in commands:
        som.victim_command(node, command)
    return som.state()


def test_the_incremental_merge_is_merge_maps_to_the_bit() -> None:
    """Five robots of a real run (alpha; charlie 0.4 m west and 4 s behind; bravo 0.2 m east
    and 8 s behind; delta 30 m west, without a datum at first) change one at a time over 40
    s, as a base's mirrors do: bravo restarts from an early map (its cells taken out),
    charlie's datum moves, delta leaves and comes back, a last robot's swept cells free every
    wall charlie saw (the walls its joins were refused at), and the operator confirms,
    discards and resets victims (sent back to the robots' maps). After every change the
    merger's team map, with the decisions laid over it, is merge_maps's to the bit; it
    merged again only the robots it had to."""
    snaps = paper_snapshots()
    assert snaps[0].datum is None  # the run's first map, before its first fix
    merger, book, book_ref = TeamMerger(), TeamDecisions(), TeamDecisions()
    cache = EvidenceCache()  # the reference's re-expressed cells (the same team maps)
    robots: dict[str, MapState] = {}
    charlie_west = 0.4
    commands = iter(('confirm', 'discard', 'reset', 'confirm'))
    merges = decided = 0

    def step(name: str, state: MapState | None) -> None:
        nonlocal merges
        if state is None:
            robots.pop(name, None)
        else:
            robots[name] = state
        maps = _maps(robots)
        if not any(m.state.datum is not None for m in maps):
            return
        got, want = merger.merge(maps), merge_maps(maps, cache=cache)
        merges += 1
        _same(got, want, encoded=merges % 3 == 0)
        decided_got, decided_want = book.apply(got), book_ref.apply(want)
        assert decided_got == decided_want
        if len(book) and merges % 3 == 0:
            assert _bytes(decided_got) == _bytes(decided_want)

    for k in range(len(snaps)):
        step('alpha', snaps[k])
        if k % 2 == 0:
            step('charlie', _east(snaps[max(0, k - 4)], -charlie_west))
        if k % 3 == 0:
            step('bravo', _east(snaps[max(0, k - 8) if k != 24 else 3], 0.2))
        if k not in (27, 28):
            step('delta', _east(snaps[max(0, k - 2)], 30.0))
        else:
            step('delta', None)
        if k == 20:
            charlie_west = 0.5
        if k == 33:
            step('sweeper', _swept_over(robots['charlie']))
        if k in (15, 22, 30, 36) and (
                shown := shown_victims(reference := merge_maps(_maps(robots), cache=cache))):
            team = merger.merge(_maps(robots))
            command = next(commands)
            decided += 1
            victim = shown[k % len(shown)]
            book.decide(team, victim, command, float(k))
            book_ref.decide(reference, victim, command, float(k))
            for s in team.sightings[victim]:
                sent = book.for_robot(s.robot, robots[s.robot])
                assert sent == book_ref.for_robot(s.robot, robots[s.robot])
                step(s.robot, _commanded(robots[s.robot], sent))
    counts = merger.counts
    assert decided >= 3 and counts['merges'] == merges + decided
    assert counts['wall_tests_changed'] >= 1  # the sweeper's cells: a merge started earlier
    assert counts['grids_loaded'] >= 4  # first, bravo's restart, charlie's datum, delta left
    # only the robots from the first changed one on are merged again
    assert counts['robots_merged'] < 0.75 * counts['merges'] * len(ORDER)
    assert len(book) > 0
