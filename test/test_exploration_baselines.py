"""`csom eval --controller frontier --exploration-baselines`: each baseline a method of its
own run (csom_mapper/evaluation/simulated.py), with the exploring metrics, the series of
explored_fraction per method, the table and the figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from csom_mapper.cli import main
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.simulated import make_world, simulate
from csom_mapper.evaluation.spec import (
    EXPLORATION_BASELINES,
    EXPLORATION_METRICS,
    METRICS,
    EvalOptions,
    SeedResult,
)

pytestmark = pytest.mark.slow  # four short simulated runs of a small world: about 5 s

@pytest.fixture(scope='module')
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`csom eval` of small seed 0 for 4 s: the frontier run and its three baselines; --out."""
    out = tmp_path_factory.mktemp('eval')
    code = main(['eval', '--scenario', 'small', '--seeds', '0', '--controller', 'frontier',
                 '--exploration-baselines', '--duration', '4', '--gps-noise', '0.3',
                 '--methods', 'csom-projected', '--jobs', '1', '--out', str(out)])
    assert code == 0
    return out


@pytest.fixture(scope='module')
def result(evaluated: Path) -> SeedResult:
    """The run of results.json."""
    run = json.loads((evaluated / 'results.json').read_text())['runs'][0]
    return SeedResult(run['seed'], run['methods'], run['info'])


def test_every_baseline_is_a_method_from_a_run_of_its_own(result: SeedResult) -> None:
    """The methods are the frontier run's csom-projected and the three baselines, each with
    every metric and the exploring ones; each baseline's run drove its own controller, and
    its path_length_m is its own run's, not the frontier run's."""
    assert list(result.methods) == ['csom-projected', *EXPLORATION_BASELINES]
    for scores in result.methods.values():
        assert set(scores) == {*METRICS, *EXPLORATION_METRICS}
        assert 0.0 < scores['explored_fraction'] <= 1.0
    runs = result.info['baseline_runs']
    assert {name: run['controller'] for name, run in runs.items()} == EXPLORATION_BASELINES
    assert result.methods['csom-projected']['path_length_m'] == result.info['path_length_m']
    # the scripted tour's own run, the same as a plain run of its controller
    _, _, oracle = simulate(make_world('small', 0), EvalOptions(
        scenario='small', controller='path', duration=4.0, gps_noise=0.3), 0)
    assert result.methods['scripted-oracle']['path_length_m'] == oracle['path_length_m']
    lengths = {scores['path_length_m'] for scores in result.methods.values()}
    assert len(lengths) == 4  # four drives, four lengths


def test_the_series_has_one_line_per_method_ending_at_its_final_value(result: SeedResult) -> None:
    """info['explored_fraction']: the times every 10 s to the duration, and per method a
    non-decreasing series whose last value is the method's explored_fraction."""
    series = result.info['explored_fraction']
    assert series['t_s'] == [0.0, 4.0]
    for name, scores in result.methods.items():
        values = series[name]
        assert len(values) == 2 and values[0] <= values[1]
        assert values[-1] == scores['explored_fraction']


def test_baselines_need_the_frontier_controller() -> None:
    """Baselines beside another controller are refused by name."""
    with pytest.raises(EvalError, match='frontier'):
        EvalOptions(controller='path', exploration_baselines=True)


def test_the_cli_writes_the_baselines_table_and_figure(evaluated: Path) -> None:
    """results.json's summary has the four methods with the exploring metrics, results.md
    their rows, and explored_fraction.png is written."""
    document = json.loads((evaluated / 'results.json').read_text())
    assert list(document['summary']) == ['csom-projected', *EXPLORATION_BASELINES]
    assert 'explored_fraction' in document['summary']['reactive']
    assert document['options']['exploration_baselines'] is True
    assert (evaluated / 'explored_fraction.png').stat().st_size > 1000
    assert 'scripted-oracle' in (evaluated / 'results.md').read_text()
