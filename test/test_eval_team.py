"""`csom eval --robots N --comms C`: a team's run scored at its base (csom_mapper/evaluation/
team.py): the paper world with two robots over a perfect link and over a rendezvous."""

from __future__ import annotations

from pathlib import Path

import pytest

from csom_mapper import cli
from csom_mapper.evaluation.spec import EvalOptions, SeedResult
from csom_mapper.evaluation.team import (
    RENDEZVOUS_SHARE,
    TEAM_METHODS,
    TEAM_METRICS,
    TeamOptions,
    evaluate_team_seed,
)

pytestmark = pytest.mark.slow

OPTIONS = EvalOptions(scenario='paper', gps_noise=0.3)
#: one robot's time to every victim in the paper world (test/test_eval_paper_table.py's pin)
ONE_ROBOT_S = 81.4
Pair = tuple[SeedResult, SeedResult]


@pytest.fixture(scope='module')
def perfect() -> Pair:
    """Seed 0, two robots, a perfect link, run twice."""
    return (evaluate_team_seed(OPTIONS, TeamOptions(2, 'perfect'), 0),
            evaluate_team_seed(OPTIONS, TeamOptions(2, 'perfect'), 0))


def test_two_robots_report_every_person_once_and_sooner(perfect: Pair) -> None:
    """At the base: every person, one report each, reachable over one graph, nothing through
    a wall; every person known within 2 s of a robot's map reporting it; all of them sooner
    than one robot finds them; the radio carries a small part of the sensors' bytes."""
    result = perfect[0]
    assert list(result.methods) == list(TEAM_METHODS)
    team = result.methods['team']
    assert list(team) == list(TEAM_METRICS)
    assert team['recall'] == 1.0 and team['false_victims'] == 0.0
    assert team['duplicate_reports'] == 1.0
    assert team['reachable'] == 1.0 and team['components'] == 1.0
    assert team['edges_through_walls'] == 0.0
    assert team['report_latency_p95_s'] is not None and team['report_latency_p95_s'] <= 2.0
    assert team['time_to_all_victims_s'] is not None
    assert team['time_to_all_victims_s'] < 0.8 * ONE_ROBOT_S
    assert team['raw_to_team_ratio'] > 10.0
    assert result.info['robots'] == 2 and len(result.info['robot_nodes']) == 2
    assert all(n > 0 for n in result.info['robot_nodes'])
    assert result.info['base_rejections'] == {}
    side = result.methods['team-no-merge']
    assert side['recall'] == 1.0 and side['components'] is None


def test_a_team_run_is_deterministic(perfect: Pair) -> None:
    """The same seed gives the same scores and facts, the wall time aside."""
    a, b = perfect
    assert a.methods == b.methods
    assert {k: v for k, v in a.info.items() if k != 'wall_s'} == \
        {k: v for k, v in b.info.items() if k != 'wall_s'}


def test_a_rendezvous_brings_every_person_to_the_base_at_contact() -> None:
    """No link until the last tenth of the planned run: the base learns of the persons only
    then, and knows all of them within 30 s of contact."""
    result = evaluate_team_seed(OPTIONS, TeamOptions(2, 'rendezvous'), 0)
    team = result.methods['team']
    contact = (1.0 - RENDEZVOUS_SHARE) * result.info['planned_s']
    assert team['recall'] == 1.0 and team['duplicate_reports'] == 1.0
    assert team['time_to_all_victims_s'] is not None
    assert contact <= team['time_to_all_victims_s'] <= contact + 30.0
    assert team['report_latency_p50_s'] > 5.0  # held by the radio, not by the maps
    assert result.info['relay'].get('no_link', 0) > 0


@pytest.mark.parametrize(('argv', 'match'), [
    (['--comms', 'dropout'], '--comms is for a team: give --robots N too'),
    (['--return-home'], '--return-home is for a team: give --robots N too'),
    (['--robots', '1', '--return-home'], '--return-home ends the tours of a team'),
    (['--robots', '0'], '--robots:'),
    (['--robots', '9'], '--robots:'),
    (['--robots', '2', '--methods', 'gng'], 'not with --methods'),
    (['--robots', '2', '--sweep', 'gps_noise=0.1,0.3'], 'not with --sweep'),
    (['--robots', '2', '--controller', 'explore'], 'not with --controller explore'),
    (['--robots', '2', '--controller', 'grid-frontier'], 'not with --controller grid-frontier'),
    (['--robots', '2', '--controller', 'frontier', '--exploration-baselines'],
     'not with --robots'),
    (['--robots', '2', '--controller', 'frontier', '--return-home'],
     'not with --controller frontier'),
    (['--goal-sharing', 'off'], '--goal-sharing is for a team: give --robots N too'),
    (['--robots', '2', '--goal-sharing', 'on'], 'give --controller frontier too'),
])
def test_a_bad_team_is_one_line_and_exit_2(argv: list[str], match: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """--comms alone, a robot count the sim refuses, a team with --methods, --sweep, an
    explorer other than the frontier one, or the frontier one with the baselines or the way
    home: one line, exit 2, nothing written."""
    assert cli.main(['eval', '--seeds', '0', '--out', str(tmp_path / 'out'), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith('csom eval: ') and match in err and 'Traceback' not in err
    assert not (tmp_path / 'out').exists()


def test_the_command_line_writes_the_team_table_and_its_json(
        perfect: Pair, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`csom eval --robots 2 --json`: results.md with the team's methods and metrics,
    results.json with the team, the JSON line last; the scores are evaluate_team_seed's."""
    import json

    out = tmp_path / 'out'
    assert cli.main(['eval', '--scenario', 'paper', '--seeds', '0', '--gps-noise', '0.3',
                     '--robots', '2', '--jobs', '1', '--json', '--out', str(out)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line['team'] == {'robots': 2, 'comms': 'perfect', 'return_home': False}
    assert list(line['methods']) == list(TEAM_METHODS)
    assert list(line['methods']['team']) == list(TEAM_METRICS)
    document = json.loads((out / 'results.json').read_text(encoding='utf-8'))
    assert document['team'] == line['team'] and document['runs'][0]['seed'] == 0
    assert document['runs'][0]['methods'] == json.loads(json.dumps(perfect[0].methods))
    table = (out / 'results.md').read_text(encoding='utf-8')
    assert '| team |' in table and '| team-no-merge |' in table
    assert 'duplicate_reports' in table.splitlines()[2]


@pytest.fixture(scope='module')
def dropout() -> SeedResult:
    """Seed 0, two robots, the dropout link, the tours as they are (no way home)."""
    return evaluate_team_seed(OPTIONS, TeamOptions(2, 'dropout'), 0)


def test_without_the_merge_a_base_reports_only_what_reached_it(dropout: SeedResult) -> None:
    """Over the dropout link robot 1's last persons never reach the base: the team map and
    the unmerged mirrors hold the same persons, fewer than the robots found on board."""
    result = dropout
    team, side = result.methods['team'], result.methods['team-no-merge']
    on_board = sum(result.info['robot_victims'])
    assert team['recall'] is not None and side['recall'] is not None
    assert side['recall'] == team['recall'] < 1.0
    assert round(side['recall'] * result.info['true_victims']) < on_board
    assert result.info['relay'].get('no_link', 0) > 0


def test_robots_that_come_home_bring_their_persons_to_the_base(dropout: SeedResult) -> None:
    """The same dropout run with each tour ending back at the entrance: what the robots
    found out of range reaches the base when they come back into it, every person once."""
    home = evaluate_team_seed(OPTIONS, TeamOptions(2, 'dropout', return_home=True), 0)
    assert dropout.methods['team']['recall'] < 1.0
    assert home.methods['team']['recall'] == 1.0
    assert home.methods['team']['duplicate_reports'] == 1.0
    assert home.info['relay'].get('no_link', 0) > 0  # the link did drop on the way


def test_the_command_line_runs_a_team_that_explores(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """`--robots 2 --controller frontier --goal-sharing off`: the team explores, the goals
    not shared (no claim taken at the base), and results.json says so."""
    import json

    out = tmp_path / 'out'
    assert cli.main(['eval', '--scenario', 'paper', '--seeds', '0', '--gps-noise', '0.3',
                     '--odometry', '--robots', '2', '--controller', 'frontier',
                     '--goal-sharing', 'off', '--duration', '12', '--jobs', '1', '--json',
                     '--out', str(out)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line['team'] == {'robots': 2, 'comms': 'perfect', 'return_home': False,
                            'controller': 'frontier', 'goal_sharing': False}
    info = json.loads((out / 'results.json').read_text(encoding='utf-8'))['runs'][0]['info']
    assert info['controller'] == 'frontier' and info['share_goals'] is False
    assert info['claims'] == {} and info['boards'] == []
    assert info['sim_s'] == 12.0 and info['path_length_m'][0] > 0.5
