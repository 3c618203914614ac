"""A team's frontier goals shared out (csom_mapper/core/team_goals.py): the claim and board
packets, the base settling two claims on one goal, a robot's board ageing, the planner
keeping away from the goals others keep, and a team's run in which no two robots head for
the same frontier for longer than the radio takes to tell them."""

from __future__ import annotations

import math

import pytest
from test_frontiers import corridor, drive

from csom_mapper.core.frontiers import FrontierPlanner, find_frontiers
from csom_mapper.core.team_goals import (
    CLAIM_RADIUS,
    CLAIM_TTL_S,
    SEEN_RADIUS,
    GoalBoard,
    GoalClaimer,
)
from csom_mapper.core.team_link import (
    MAX_BOARD,
    Board,
    Claim,
    LinkError,
    board_packet,
    claim_packet,
    read_board,
    read_claim,
)
from csom_mapper.evaluation.spec import EvalOptions, SeedResult
from csom_mapper.evaluation.team import (
    ACK_PERIOD_S,
    DELTA_PERIOD_S,
    TeamOptions,
    evaluate_team_seed,
)

KEY = b'k' * 32
TEAM = ('robot1', 'robot2', 'robot3')


# ------------------------------------------------------------------------------ packets


def test_a_claim_and_a_board_come_back_as_sent() -> None:
    """Both packets read back to the bit, signed and unsigned, with and without a goal."""
    for key in (None, KEY):
        for claim in (Claim('robot1', 2, 7, (1.25, -3.5), 4.75, (0.5, 0.25)),
                      Claim('robot2', 1, 1, None, 0.0, (-2.0, 3.0))):
            assert read_claim(claim_packet(claim, key), key) == claim
        board = Board('robot3', 1, 9, ((0.1, 0.2), (-5.0, 7.5)), ((1.0, 1.5),))
        assert read_board(board_packet(board, key), key) == board
    full = Board('robot1', 0, 1, tuple((float(k), 0.0) for k in range(MAX_BOARD - 3)),
                 ((0.0, 1.0),) * 3)
    assert read_board(board_packet(full, None), None) == full


@pytest.mark.parametrize('case', ['truncated', 'garbled tag', 'unsigned', 'wrong kind',
                                  'unknown robot', 'not finite'])
def test_a_bad_claim_is_refused_with_its_reason(case: str) -> None:
    """Every bad claim packet is a LinkError with the reason the base counts."""
    good = claim_packet(Claim('robot1', 1, 1, (1.0, 2.0), 3.0), KEY)
    data, team, reason = good, TEAM, ''
    if case == 'truncated':
        data, reason = good[:9], 'malformed'
    elif case == 'garbled tag':
        data, reason = good[:-1] + bytes([good[-1] ^ 1]), 'bad_tag'
    elif case == 'unsigned':
        data, reason = claim_packet(Claim('robot1', 1, 1, (1.0, 2.0), 3.0), None), 'unsigned'
    elif case == 'wrong kind':
        data, reason = board_packet(Board('robot1', 1, 1, ()), KEY), 'wrong_kind'
    elif case == 'unknown robot':
        team, reason = ('robot2',), 'unknown_robot'
    elif case == 'not finite':
        raw = bytearray(claim_packet(Claim('robot1', 1, 1, (1.0, 2.0), 3.0), None))
        raw[-8:] = bytes.fromhex('000000000000f87f')  # the cost: a NaN
        data, reason = bytes(raw), 'bad_payload'
    key = None if case == 'not finite' else KEY
    with pytest.raises(LinkError) as caught:
        read_claim(data, key, team)
    assert caught.value.reason == reason


def test_points_that_are_not_finite_are_not_sent() -> None:
    """A claim or board of a NaN or an infinity is refused before it is made."""
    with pytest.raises(ValueError, match='finite'):
        claim_packet(Claim('robot1', 1, 1, (math.nan, 0.0), 1.0), None)
    with pytest.raises(ValueError, match='finite'):
        board_packet(Board('robot1', 1, 1, ((0.0, math.inf),)), None)
    with pytest.raises(ValueError, match='at most'):
        board_packet(Board('robot1', 1, 1, ((0.0, 0.0),) * MAX_BOARD, ((1.0, 1.0),)), None)
    with pytest.raises(ValueError, match='finite'):
        claim_packet(Claim('robot1', 1, 1, None, 0.0, (math.inf, 0.0)), None)


# ------------------------------------------------------------------------ the base's board


def _claim(board: GoalBoard, robot: str, number: int, point: tuple[float, float] | None,
           cost: float, now: float = 0.0, at: tuple[float, float] = (0.0, 0.0)) -> bool:
    return board.receive(claim_packet(Claim(robot, 1, number, point, cost, at), board.key),
                         now)


def test_two_claims_on_one_goal_the_cheaper_keeps_it() -> None:
    """Two claims 0.5 m apart are one goal: the robot with the lower cost keeps it and is
    told nothing of the other; the other is told to keep away from it. A third far away is
    on both boards, and both claims are on its."""
    board = GoalBoard(TEAM)
    assert _claim(board, 'robot1', 1, (2.0, 0.0), 5.0)
    assert _claim(board, 'robot2', 1, (2.5, 0.0), 3.0)
    assert _claim(board, 'robot3', 1, (9.0, 9.0), 1.0)
    assert board.keep_away('robot2', 0.0) == [(9.0, 9.0)]
    assert board.keep_away('robot1', 0.0) == [(2.5, 0.0), (9.0, 9.0)]
    assert board.keep_away('robot3', 0.0) == [(2.0, 0.0), (2.5, 0.0)]
    # the same cost: the robot first in the team's order keeps it
    assert _claim(board, 'robot1', 2, (2.0, 0.0), 3.0)
    assert board.keep_away('robot1', 0.0) == [(9.0, 9.0)]
    assert board.keep_away('robot2', 0.0) == [(2.0, 0.0), (9.0, 9.0)]


def test_claims_farther_apart_than_the_radius_are_two_goals() -> None:
    """Claims just beyond CLAIM_RADIUS: each robot keeps its own, and keeps away from the
    other's (so neither turns to the other's goal)."""
    board = GoalBoard(TEAM[:2])
    _claim(board, 'robot1', 1, (0.0, 0.0), 1.0)
    _claim(board, 'robot2', 1, (CLAIM_RADIUS + 0.01, 0.0), 9.0)
    assert board.keep_away('robot1', 0.0) == [(CLAIM_RADIUS + 0.01, 0.0)]
    assert board.keep_away('robot2', 0.0) == [(0.0, 0.0)]


def test_an_old_claim_lapses_and_a_stale_one_is_not_taken() -> None:
    """A claim counts for CLAIM_TTL_S from its arrival (a robot gone out of range holds
    nothing for ever); a claim older than the robot's last (reordered) is counted, not
    taken; a claim without a goal clears the robot's."""
    board = GoalBoard(TEAM[:2])
    _claim(board, 'robot1', 5, (1.0, 1.0), 2.0, now=10.0)
    assert board.keep_away('robot2', 10.0 + CLAIM_TTL_S - 0.1) == [(1.0, 1.0)]
    assert board.keep_away('robot2', 10.0 + CLAIM_TTL_S) == []
    assert not _claim(board, 'robot1', 4, (7.0, 7.0), 2.0, now=11.0)
    assert board.counts['stale'] == 1
    assert board.keep_away('robot2', 11.0) == [(1.0, 1.0)]
    assert _claim(board, 'robot1', 6, None, 0.0, now=12.0)
    assert board.keep_away('robot2', 12.0) == []


def test_the_board_says_where_the_others_drove_nearest_first() -> None:
    """The other robots' waypoints nearest to the robot's claimed position, as many as the
    packet has room for beside the goals; none of its own; none once its claim lapsed."""
    board = GoalBoard(TEAM)
    _claim(board, 'robot1', 1, (9.0, 9.0), 1.0, at=(0.0, 0.0))
    _claim(board, 'robot2', 1, (-9.0, 9.0), 1.0, at=(5.0, 0.0))
    driven = {'robot1': [(0.0, 0.0), (0.5, 0.0)],
              'robot2': [(5.0, 0.0), (1.0, 0.0), (3.0, 0.0)],
              'robot3': [(0.2, 0.0), (20.0, 0.0)]}
    assert board.seen_near('robot1', 0.0, driven, 3) == [(0.2, 0.0), (1.0, 0.0), (3.0, 0.0)]
    assert board.seen_near('robot2', 0.0, driven, 2) == [(0.5, 0.0), (0.2, 0.0)]
    assert board.seen_near('robot3', 0.0, driven, 5) == []  # no claim: no position
    assert board.seen_near('robot1', CLAIM_TTL_S, driven, 3) == []
    many = {'robot2': [(float(k), 0.0) for k in range(2 * MAX_BOARD)]}
    packet = board.packets(0.0, many)['robot1']
    got = read_board(packet, None)
    assert got.points == ((-9.0, 9.0),) and len(got.seen) == MAX_BOARD - 1
    assert got.seen[:2] == ((0.0, 0.0), (1.0, 0.0))
    robot1 = GoalClaimer('robot1')
    assert robot1.take(packet, 0.0) and robot1.seen(1.0) == got.seen
    assert robot1.seen(CLAIM_TTL_S) == ()


def test_the_base_counts_what_it_refuses() -> None:
    """A garbled or foreign claim is counted by its reason, never raised."""
    board = GoalBoard(TEAM, key=KEY)
    assert not board.receive(b'\x00' * 40, 0.0)
    assert not board.receive(claim_packet(Claim('robot1', 1, 1, (0.0, 0.0), 1.0), None), 0.0)
    assert not board.receive(claim_packet(Claim('robot9', 1, 1, (0.0, 0.0), 1.0), KEY), 0.0)
    assert dict(board.counts) == {'rejected_malformed': 1, 'rejected_unsigned': 1,
                                  'rejected_unknown_robot': 1}
    with pytest.raises(ValueError, match='distinct'):
        GoalBoard(('robot1', 'robot1'))
    with pytest.raises(ValueError, match='radius'):
        GoalBoard(TEAM, radius=0.0)


def test_the_boards_reach_each_robot_and_age_there() -> None:
    """The base's packets, taken by each robot: the newest is held for CLAIM_TTL_S, an older
    one (reordered on the radio) and another robot's are refused and counted."""
    board = GoalBoard(TEAM[:2], key=KEY)
    _claim(board, 'robot1', 1, (3.0, 4.0), 1.0)
    first = board.packets(0.0)
    second = board.packets(1.0)
    robot2 = GoalClaimer('robot2', key=KEY)
    assert robot2.take(second['robot2'], 1.0)
    assert not robot2.take(first['robot2'], 1.5)
    assert not robot2.take(second['robot1'], 1.5)
    assert robot2.keep_away(1.0 + CLAIM_TTL_S - 0.1) == ((3.0, 4.0),)
    assert robot2.keep_away(1.0 + CLAIM_TTL_S) == ()
    assert dict(robot2.counts) == {'taken': 1, 'stale': 1, 'rejected_other_robot': 1}
    # the robot's claims are numbered, so the base takes each once
    robot1 = GoalClaimer('robot1', key=KEY)
    packets = [robot1.claim((1.0, 1.0), 2.0), robot1.claim(None, 7.0)]
    fresh = GoalBoard(TEAM[:2], key=KEY)
    assert [fresh.receive(p, 0.0) for p in packets] == [True, True]
    assert not fresh.receive(packets[0], 0.0)
    assert fresh.claims['robot1'][0].point is None


# --------------------------------------------------------------------------- the planner


def _two_ways() -> tuple[object, tuple[float, float]]:
    """A corridor driven from x = 0 to 2 with a gap in its south wall at x 0.9-1.8 and its
    west end open: two ways on, more than CLAIM_RADIUS apart."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=(0.9, 1.8), west_open=True))
    return som, (2.0, 0.0)


def test_the_planner_keeps_away_from_a_goal_another_keeps() -> None:
    """With the cheapest frontier's goal kept by another robot, the goal is a frontier
    farther than the radius from it; a goal held there is given up once the board says so;
    with every frontier kept by others the robot has no goal and is not finished."""
    som, at = _two_ways()
    frontiers = find_frontiers(som, at)
    alone = FrontierPlanner().next_goal(som, at, 0.0)
    assert alone is not None and alone == frontiers[0]
    others = [f for f in frontiers if math.dist(f.point, alone.point) >= CLAIM_RADIUS]
    assert others, 'the map has a second way on'
    planner = FrontierPlanner()
    goal = planner.next_goal(som, at, 0.0, avoid=[alone.point], avoid_radius=CLAIM_RADIUS)
    assert goal is not None and math.dist(goal.point, alone.point) >= CLAIM_RADIUS
    assert goal == others[0]
    # a goal held, then kept by another robot: given up for the next
    held = FrontierPlanner()
    assert held.next_goal(som, at, 0.0) == alone
    moved = held.next_goal(som, at, 1.0, avoid=[alone.point], avoid_radius=CLAIM_RADIUS)
    assert moved == others[0] and held.yielded == 1
    # where another robot drove, within SEEN_RADIUS, is no goal either
    drove = FrontierPlanner()
    goal = drove.next_goal(som, at, 0.0, seen=[alone.point], seen_radius=SEEN_RADIUS)
    assert goal is not None and math.dist(goal.point, alone.point) >= SEEN_RADIUS
    assert goal == next(f for f in frontiers if math.dist(f.point, alone.point) >= SEEN_RADIUS)
    # every frontier where others drove: the robot goes on through there
    assert FrontierPlanner().next_goal(som, at, 0.0, seen=[f.point for f in frontiers],
                                       seen_radius=SEEN_RADIUS) == alone
    # every frontier kept by others: no goal, not finished
    everything = [f.point for f in frontiers]
    none = FrontierPlanner()
    assert none.next_goal(som, at, 0.0, avoid=everything, avoid_radius=CLAIM_RADIUS) is None
    assert not none.finished


# ----------------------------------------------------------------------------- a team run


def _team_run(share: bool, duration: float) -> SeedResult:
    """Two robots exploring the paper world on their own maps' goals, GPS 0.3 m with
    odometry, over a perfect link."""
    options = EvalOptions(scenario='paper', controller='frontier', odometry=True,
                          gps_noise=0.3, duration=duration)
    return evaluate_team_seed(options, TeamOptions(robots=2, share_goals=share), 0)


def test_no_two_robots_head_for_one_frontier_longer_than_the_radio_takes() -> None:
    """With the goals shared out, two robots' goals lie within CLAIM_RADIUS of each other
    only while a claim and the board that answers it are on their way (a delta period, an
    ack period and a replan); each robot's own map alone sends the second robot after the
    first's frontiers for most of the run."""
    shared, alone = _team_run(True, 45.0), _team_run(False, 45.0)
    bound = DELTA_PERIOD_S + ACK_PERIOD_S + 1.0 + 0.05
    assert shared.info['shared_goal_longest_s'] <= bound, shared.info
    assert alone.info['shared_goal_longest_s'] > 3 * bound, alone.info
    assert alone.info['shared_goal_s'] > 5 * shared.info['shared_goal_s'], (shared.info,
                                                                            alone.info)
    assert shared.info['claims']['taken'] > 0 and not alone.info['claims']
    assert all(b['taken'] > 0 for b in shared.info['boards'])
    for info in (shared.info, alone.info):
        assert all(length > 1.0 for length in info['path_length_m']), info  # both explored


def test_a_team_that_explores_is_the_same_run_for_a_seed() -> None:
    """The same seed gives the same team run, goals and map, to the bit."""
    first, second = _team_run(True, 15.0), _team_run(True, 15.0)
    assert first.methods == second.methods
    assert {k: v for k, v in first.info.items() if k != 'wall_s'} == \
        {k: v for k, v in second.info.items() if k != 'wall_s'}


def test_a_team_of_one_explores_alone() -> None:
    """One robot on frontier as a team: it drives (its one Simulation takes the explorer),
    claims its goals, and its boards name no goal to keep away from."""
    options = EvalOptions(scenario='paper', controller='frontier', odometry=True,
                          gps_noise=0.3, duration=10.0)
    result = evaluate_team_seed(options, TeamOptions(robots=1), 0)
    assert result.info['path_length_m'][0] > 0.5 and result.info['claims']['taken'] >= 9
    assert result.info['shared_goal_s'] == 0.0 and result.info['boards'][0]['taken'] >= 9
