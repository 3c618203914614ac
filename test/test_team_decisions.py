"""The operator's decisions at the base (csom_mapper/core/team_decisions.py): kept by the
robots' nodes, laid over every new merge, following the person, sent back until done."""

from __future__ import annotations

import pytest
from test_team_merge import robot_map

from csom_mapper.core.errors import VictimError
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState
from csom_mapper.core.team_decisions import TeamDecisions
from csom_mapper.core.team_merge import RobotMap, merge_maps, shown_victims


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
