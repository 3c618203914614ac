"""The team map (csom_mapper.core.team_merge, `csom team merge`): two robots' maps of one
world become one map with one node per victim, in one datum, deterministic, and bad input is
a message."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from csom_mapper import cli
from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState, PriorEdge, PriorNode
from csom_mapper.core.team_merge import (
    RobotMap,
    TeamMergeError,
    merge_maps,
    shown_victims,
)
from csom_mapper.formats.mapfile import encode_map, map_to_dict, save_som

WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM
DATUM = (47.0, 8.0, 400.0)


def robot_map(noise: float, *, victim: tuple[float, float] = (3.0, 0.6),
              wall: bool = True) -> ConstructiveSOM:
    """A 4 m walk east along a corridor (a wall 0.5 m north), a person seen from it; `noise`
    shifts the walk north (two robots' GPS disagreeing)."""
    som = ConstructiveSOM(CsomParams(), datum=DATUM)
    if wall:
        som.see_obstacles([(0.1 * k, 0.5 + noise) for k in range(-5, 45)])
    for k in range(41):
        som.observe(Observation(WP, (0.1 * k, noise, 0.0), 0.9, stamp=0.1 * k))
    for k in range(6):
        som.observe(Observation(VI, (victim[0], victim[1] - 0.7 + noise, 0.12), 0.9,
                                stamp=5.0 + k, frame=5.0 + k))
    return som


def test_two_robots_of_one_corridor_make_one_map_with_one_victim() -> None:
    """Two robots' maps of the same corridor: the waypoints merge place by place, the person
    is one victim seen by both, the edges keep their evidence summed."""
    a, b = robot_map(0.0), robot_map(0.05)
    team = merge_maps([RobotMap('a', a.state()), RobotMap('b', b.state())])
    shown = shown_victims(team)
    assert len(shown) == 1
    assert [s.robot for s in team.sightings[shown[0]]] == ['a', 'b']
    waypoints = [n for n in team.state.nodes if n.kind is WP]
    assert len(waypoints) == len([n for n in a.nodes if n.kind is WP])
    assert set(team.node_map['a'].values()) == set(team.node_map['b'].values())
    evidence_a = sum(e.evidence for e in a.edges)
    evidence_b = sum(e.evidence for e in b.edges)
    assert sum(ev for _, _, ev in team.state.edges) == evidence_a + evidence_b
    merged = ConstructiveSOM.from_state(team.state)  # a map like any other
    assert merged.shown_victims() == shown and merged.route_to_victim() is not None


def _south(wall: bool) -> ConstructiveSOM:
    """A robot walking 0.45 m south of robot_map's corridor, beyond a wall it saw (or not)."""
    som = ConstructiveSOM(CsomParams(), datum=DATUM)
    if wall:
        som.see_obstacles([(0.05 * k, -0.225) for k in range(-10, 90)])
    for k in range(41):
        som.observe(Observation(WP, (0.1 * k, -0.45, 0.0), 0.9, stamp=0.1 * k))
    return som


def test_never_merged_across_a_wall_either_saw() -> None:
    """Two robots' walks 0.45 m apart (within the insertion distance) on either side of a
    wall one of them saw stay two corridors; without the wall their places merge."""
    north = robot_map(0.0, wall=False)
    team = merge_maps([RobotMap('n', north.state()), RobotMap('s', _south(True).state())])
    joined = set(team.node_map['n'].values()) & set(team.node_map['s'].values())
    assert joined == {0}  # the entrance only: both robots started there
    control = merge_maps([RobotMap('n', north.state()), RobotMap('s', _south(False).state())])
    assert len(set(control.node_map['n'].values()) & set(control.node_map['s'].values())) > 1


def _moved(state: MapState, east: float) -> MapState:
    """The same map as made by a robot whose datum lies `east` m east of DATUM."""
    here = EnuFrame(*DATUM)
    datum = here.to_geodetic(east, 0.0, 0.0)
    there = EnuFrame(*datum)
    nodes = [n._replace(position=there.to_enu(*here.to_geodetic(*n.position)))
             for n in state.nodes]
    return state._replace(datum=datum, nodes=nodes, obstacles=(), swept=())


def test_a_robot_of_another_datum_is_re_expressed_in_the_team_datum() -> None:
    """A robot whose map has another datum lands where its places are, not at its numbers."""
    a = robot_map(0.0)
    b = _moved(robot_map(0.0).state(), 30.0)
    team = merge_maps([RobotMap('a', a.state()), RobotMap('b', b)])
    assert team.offsets['b'][0] == pytest.approx(30.0, abs=1e-6)
    assert len(shown_victims(team)) == 1
    for node_id, team_id in team.node_map['b'].items():
        if node_id:  # the robot's entrance is at its own datum
            assert team_id in team.node_map['a'].values()


def test_one_person_against_a_wall_is_one_victim() -> None:
    """The IR hits a person's body (and the wall behind): two robots' nodes of that person,
    0.1 m apart with hits between them, are one victim; victim_body_radius exempts the body."""
    import math

    person = (3.0, -0.6)  # outside the band the robots swept

    def with_body(noise: float) -> ConstructiveSOM:
        som = robot_map(noise, victim=(3.0, 0.1), wall=False)
        som.see_obstacles([(person[0] + 0.1 * math.cos(0.3 * k),
                            person[1] + noise + 0.1 * math.sin(0.3 * k)) for k in range(21)])
        return som

    a, b = with_body(0.0), with_body(0.1)
    team = merge_maps([RobotMap('a', a.state()), RobotMap('b', b.state())])
    assert len(shown_victims(team)) == 1
    no_body = merge_maps([RobotMap('a', a.state()), RobotMap('b', b.state())],
                         params=CsomParams(victim_body_radius=0.0))
    assert len(shown_victims(no_body)) == 2


def test_merge_is_deterministic_and_refuses_what_it_cannot_merge() -> None:
    """The same maps give the same bytes; a map without a datum is refused with its reason,
    no datum at all or one name twice is an error."""
    maps = [RobotMap('a', robot_map(0.0).state()), RobotMap('b', robot_map(0.05).state())]
    first = encode_map(map_to_dict(merge_maps(maps).state))
    assert encode_map(map_to_dict(merge_maps(maps).state)) == first
    lost = ConstructiveSOM(CsomParams())
    team = merge_maps([*maps, RobotMap('c', lost.state())])
    assert team.refused and team.refused[0][0] == 'c' and 'no datum' in team.refused[0][1]
    assert encode_map(map_to_dict(team.state)) == first
    with pytest.raises(TeamMergeError, match='no map with a datum'):
        merge_maps([RobotMap('c', lost.state())])
    with pytest.raises(TeamMergeError, match="two maps of robot 'a'"):
        merge_maps([maps[0], maps[0]])


def test_operator_decisions_win_and_apart_persons_stay_apart() -> None:
    """A victim one robot's operator discarded stays discarded in the team map."""
    a, b = robot_map(0.0), robot_map(0.05)
    (v,) = b.shown_victims()
    b.victim_command(v, 'discard')
    team = merge_maps([RobotMap('a', a.state()), RobotMap('b', b.state())])
    assert shown_victims(team) == []
    assert [r.state.value for r in team.state.victims] == ['discarded']


def test_cli_writes_the_team_map_and_its_provenance(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """`csom team merge` writes map.json (loads as a map) and team.json; bad input exits 1/2."""
    save_som(robot_map(0.0), tmp_path / 'a.json')
    save_som(robot_map(0.05), tmp_path / 'b.json')
    out = tmp_path / 'team'
    assert cli.main(['team', 'merge', f'alpha={tmp_path / "a.json"}', str(tmp_path / 'b.json'),
                     '--out', str(out)]) == 0
    assert '1 victims reported (seen by 2 robots)' in capsys.readouterr().out
    doc = json.loads((out / 'team.json').read_text())
    assert [r['robot'] for r in doc['robots']] == ['alpha', 'robot_2']
    from csom_mapper.formats.mapfile import load_som
    assert len(load_som(out / 'map.json').shown_victims()) == 1
    assert cli.main(['team', 'merge', str(tmp_path / 'nope.json'), '--out', str(out)]) == 1
    assert cli.main(['team', 'merge', str(tmp_path / 'a.json'), '--datum', '95,0,0',
                     '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'Traceback' not in err and 'latitude' in err


def test_the_indexed_nearest_is_the_scan_in_id_order() -> None:
    """The team's nearest-node query over its cells gives what a scan of every node in id
    order gives (the nearest strictly within the radius, not the robot's own, not set apart,
    not walled off; the lowest id on a tie), also after joins moved nodes across cells and
    with walls in the grid: 2,000 seeded queries."""
    import math
    import random

    from csom_mapper.core.state import Node
    from csom_mapper.core.team_merge import _Team, _walled

    rng = random.Random(5)
    params = CsomParams()
    team = _Team(params)
    team.grid.load([(i, 40, 1) for i in range(0, 200)], [])  # a wall along y = 2.0..2.05
    kinds = (NodeClass.WAYPOINT, NodeClass.VICTIM)

    def scan(kind: NodeClass, p: tuple[float, float, float], radius: float, robot: str,
             apart: set[int]) -> int:
        best, best_d2 = -1, radius * radius
        body = params.victim_body_radius if kind is NodeClass.VICTIM else 0.0
        for i, k in enumerate(team.kinds):
            if k is not kind or robot in team.members[i] or i in apart:
                continue
            q = team.pos[i]
            d2 = (q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2 + (q[2] - p[2]) ** 2
            if d2 < best_d2 and not _walled(team.grid, p, q, body):
                best, best_d2 = i, d2
        return best

    checked = 0
    for step in range(2000):
        kind = kinds[step % 2]
        p = (round(rng.uniform(0, 4), 1), round(rng.uniform(0, 4), 1), rng.choice((0.0, 0.1)))
        robot = rng.choice(('a', 'b', 'c'))
        radius = params.waypoint_insertion_distance if kind is NodeClass.WAYPOINT \
            else params.victim_merge_radius
        apart = set(rng.sample(range(len(team.kinds)), min(2, len(team.kinds))))
        got = team.nearest(kind, p, radius, robot, apart)
        assert got == scan(kind, p, radius, robot, apart), (step, p, kind)
        checked += got >= 0
        node = Node(len(team.kinds), kind, p, rng.randint(1, 5), 0.9, False)
        if got >= 0 and rng.random() < 0.5:
            team.join(got, node, p, robot)
        else:
            team.add(node, p, robot)
    assert checked > 300  # most queries found a node: the tie and wall rules were exercised
    assert not math.isnan(team.pos[-1][0])


def _prior_map(nodes: list[tuple[float, float]], edges: list[tuple[int, int]],
               hits: list[tuple[float, float]] = ()) -> ConstructiveSOM:
    """A robot's map of waypoints at `nodes` (the first its entrance), `edges` between them,
    and obstacle hits at `hits`."""
    som = ConstructiveSOM(CsomParams(), datum=DATUM)
    som.add_prior([PriorNode(k, WP, x, y, 0.0, 1, 0.9, k == 0) for k, (x, y) in enumerate(nodes)],
                  [PriorEdge(a, b, 1) for a, b in edges])
    if hits:
        som.see_obstacles(list(hits))
    return som


def test_an_edge_moved_by_a_join_across_a_wall_is_not_kept_unless_it_alone_connects() -> None:
    """Robot a's corridor (0, 0)-(1, 0)-(2, 0), and a way round from the entrance below it
    through (0.5, -0.4); robot b's place at (1, 0.48) joins a's (1, 0) (in reach, nothing
    between), so the team node lies at their mean, (1, 0.24), and a's edge from the
    entrance would run through the wall b saw at x = 0.9 beside the corridor, off the band
    a swept: the team map leaves it out and keeps the others. Without the way round that
    edge alone joins the entrance to the rest: it stays. Without the wall every edge stays."""
    corridor = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (0.5, -0.4)]
    a = _prior_map(corridor, [(0, 1), (1, 2), (0, 3), (1, 3)])
    wall = [(0.9, 0.18 + 0.02 * k) for k in range(17)]
    b = _prior_map([(0.0, 0.0), (1.0, 0.48)], [], wall)
    team = merge_maps([RobotMap('a', a.state()), RobotMap('b', b.state())])
    joined = team.node_map['a'][1]
    assert team.node_map['b'][1] == joined
    assert team.state.nodes[joined].position[:2] == pytest.approx((1.0, 0.24))
    entrance = team.node_map['a'][0]
    edges = {(x, y) for x, y, _ in team.state.edges}
    assert (min(entrance, joined), max(entrance, joined)) not in edges
    assert len(edges) == 3
    alone = _prior_map(corridor[:3], [(0, 1), (1, 2)])
    bridged = merge_maps([RobotMap('a', alone.state()), RobotMap('b', b.state())])
    assert len(bridged.state.edges) == 2
    control = merge_maps([RobotMap('a', a.state()),
                          RobotMap('b', _prior_map([(0.0, 0.0), (1.0, 0.48)], []).state())])
    assert len(control.state.edges) == 4
