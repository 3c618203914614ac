"""The operator's decisions at the base (csom_mapper/core/team_decisions.py): kept by the
robots' nodes, laid over every new merge, following the person, sent back until done."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_team_merge import robot_map

from csom_mapper.core.errors import VictimError
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState
from csom_mapper.core.team_decisions import TeamDecisions
from csom_mapper.core.team_link import DeltaReceiver, DeltaSender
from csom_mapper.core.team_merge import RobotMap, merge_maps, shown_victims
from csom_mapper.formats.team_files import TeamFileError, load_base_decisions, save_base


def _state(team_state: MapState, victim: int) -> str:
    return ConstructiveSOM.from_state(team_state).victim(victim).state.value


def test_a_discard_at_the_base_outlasts_what_the_robots_send_later() -> None:
    """Robot a reports a person; the operator discards it at the base. Robot a sends its map
    again (its node still active) and robot b joins with the same person: the team victim
    stays discarded, and b's node now carries the decision too."""
    a = robot_map(0.0)
    team = merge_maps([RobotMap('a', a.state())])
    (victim,) = shown_victims(team)
    decisions = TeamDecisions()
    decisions.decide(team, victim, 'discard', 10.0)
    assert shown_victims(team) == [victim]  # the merge alone does not know it
    assert _state(decisions.apply(team), victim) == 'discarded'
    b = robot_map(0.05)
    later = merge_maps([RobotMap('a', robot_map(0.0).state()), RobotMap('b', b.state())])
    (again,) = [r.id for r in later.state.victims]
    state = decisions.apply(later)
    assert _state(state, again) == 'discarded'
    assert [s.robot for s in later.sightings[again]] == ['a', 'b']
    (b_node,) = b.shown_victims()
    assert decisions.for_robot('b', b.state()) == [(b_node, 'discard')]


def test_a_confirm_is_sent_back_until_the_robots_map_shows_it() -> None:
    """A confirm goes back to the robot until its own record is confirmed; the latest of two
    decisions wins; a reset gives the victim back to the evidence."""
    a = robot_map(0.0)
    team = merge_maps([RobotMap('a', a.state())])
    (victim,) = shown_victims(team)
    decisions = TeamDecisions()
    decisions.decide(team, victim, 'confirm', 5.0)
    (node,) = a.shown_victims()
    assert decisions.for_robot('a', a.state()) == [(node, 'confirm')]
    assert decisions.for_robot('a', None) == [(node, 'confirm')]
    assert decisions.for_robot('b', None) == []
    a.victim_command(node, 'confirm')
    assert decisions.for_robot('a', a.state()) == []
    assert _state(decisions.apply(team), victim) == 'confirmed'
    decisions.decide(team, victim, 'reset', 6.0)
    assert _state(decisions.apply(team), victim) == 'active'


def test_a_bad_decision_is_refused_naming_it() -> None:
    """An unknown command and a team node that is no victim: VictimError, nothing kept."""
    team = merge_maps([RobotMap('a', robot_map(0.0).state())])
    decisions = TeamDecisions()
    with pytest.raises(VictimError, match='unknown victim command'):
        decisions.decide(team, shown_victims(team)[0], 'forget', None)
    with pytest.raises(VictimError, match='no victim of the team map'):
        decisions.decide(team, 0, 'discard', None)
    assert len(decisions) == 0


def test_a_restarted_base_keeps_its_decisions(tmp_path: Path) -> None:
    """The base's autosave holds the decisions beside the mirrors: a base restarted from it
    shows a victim the operator discarded discarded, and sends the discard on, while the
    robot that saw the person (out of reach when it was decided) still reports it."""
    a = robot_map(0.0)
    sender = DeltaSender('a', 1)
    base = DeltaReceiver(['a', 'b'], base_epoch=4)
    sender.update(a.state())
    for packet in sender.due(0.0):
        base.receive(packet)
    team = base.team_map()
    assert team is not None
    (victim,) = shown_victims(team)
    decisions = TeamDecisions()
    decisions.decide(team, victim, 'discard', 12.5)
    save_base(tmp_path / 'base.json', base, decisions)

    restarted, kept = load_base_decisions(tmp_path / 'base.json', ['a', 'b'], base_epoch=5)
    assert kept.to_dict() == decisions.to_dict() and len(kept) == 1
    again = restarted.team_map()
    assert again is not None and again.state == team.state  # the same mirror, the same map
    assert _state(again.state, victim) == 'active'  # what robot a's map says
    assert _state(kept.apply(again), victim) == 'discarded'
    (node,) = a.shown_victims()
    assert kept.for_robot('a', restarted.mirror('a')) == [(node, 'discard')]
    # an autosave written without decisions restores none (a base of before them)
    save_base(tmp_path / 'bare.json', base)
    assert len(load_base_decisions(tmp_path / 'bare.json', ['a', 'b'], base_epoch=5)[1]) == 0


@pytest.mark.parametrize(('book', 'why'), [
    ({'made': 1}, 'needs made and sightings'),
    ({'made': -1, 'sightings': []}, 'made is a count'),
    ({'made': 1, 'sightings': [['a', 3, 'forget', None, 1]]}, 'is no decision'),
    ({'made': 1, 'sightings': [['a', 3, 'discard', float('nan'), 1]]}, 'is no decision'),
    ({'made': 1, 'sightings': [['a', 3, 'discard', None, 2]]}, 'is no decision'),
    ({'made': 1, 'sightings': [['a', 3, 'discard', None]]}, r'\[robot, node'),
    ({'made': 2, 'sightings': [['a', 3, 'discard', None, 1], ['a', 3, 'reset', 1.0, 2]]},
     'twice'),
])
def test_a_bad_decisions_book_is_refused_naming_it(book: dict, why: str,
                                                    tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=why):
        TeamDecisions.from_dict(book)
    base = DeltaReceiver(['a'], base_epoch=1)
    d = base.to_dict()
    d['decisions'] = book
    path = tmp_path / 'base.json'
    path.write_text(json.dumps(d))
    with pytest.raises(TeamFileError, match=f'{path}: .*{why}'):
        load_base_decisions(path, ['a'], base_epoch=2)
