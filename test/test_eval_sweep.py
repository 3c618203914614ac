"""`csom eval --sweep`: parsing, errors before any run, JSON shape, per-level scores, figures."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path
from typing import Any

import pytest

from csom_mapper import cli
from csom_mapper.cli import eval as eval_cli
from csom_mapper.evaluation import sweep as sweep_module
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.spec import METHODS, METRICS, TIMING
from csom_mapper.evaluation.sweep import METRIC_UNITS, Sweep, parse_sweep
from csom_mapper.formats.plotting import save_sweep_figure

pytestmark = pytest.mark.slow

# The paper world for 20 s: the robot reaches the first victim, and GPS noise changes the map.
SECONDS = '20'
LEVELS = (0.1, 0.6)
NOT_APPLICABLE = {
    'som': {'coverage', 'invalid_edges', 'edges_through_walls', 'components', 'reachable',
            'route_ratio', 'driven_route_ratio', 'time_to_inactive_s', 'time_to_all_victims_s'},
    'gng': {'coverage', 'components', 'reachable', 'route_ratio', 'driven_route_ratio',
            'time_to_inactive_s', 'time_to_all_victims_s'},
}
PNG = b'\x89PNG\r\n\x1a\n'


def _eval(argv: list[str]) -> tuple[int, str, str]:
    """`csom eval ARGV` on seed 1 of the paper world, one job: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(['eval', '--scenario', 'paper', '--seeds', '1', '--duration', SECONDS,
                         '--jobs', '1', *argv])
    return code, out.getvalue(), err.getvalue()


def _last_json(stdout: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(stdout.strip().splitlines()[-1])
    return doc


@pytest.mark.parametrize(('text', 'want'), [
    ('gps_noise=0.1,0.3,0.5,1.0', Sweep('gps_noise', (0.1, 0.3, 0.5, 1.0))),
    (' odom_slip = 0, 0.02 ,0.05 ', Sweep('odom_slip', (0.0, 0.02, 0.05))),
    ('gps_noise=1', Sweep('gps_noise', (1.0,))),
    ('gps_noise=0.5,0.1', Sweep('gps_noise', (0.5, 0.1))),
    ('imu_faults=none, realistic', Sweep('imu_faults', ('none', 'realistic'))),
    ('odom_faults=realistic,none', Sweep('odom_faults', ('realistic', 'none'))),
])
def test_parse_sweep(text: str, want: Sweep) -> None:
    """NAME=L1,L2,...: spaces allowed, levels as floats in the order given."""
    assert parse_sweep(text) == want


@pytest.mark.parametrize(('text', 'match'), [
    ('wind=1,2', "unknown sweep parameter 'wind'.*gps_noise, odom_slip"),
    ('gps-noise=1', "unknown sweep parameter 'gps-noise'"),
    ('gps_noise', 'bad sweep'),
    ('gps_noise=', 'no levels'),
    ('gps_noise= ', 'no levels'),
    ('gps_noise=0.1,abc', "'abc' is not a number"),
    ('gps_noise=0.1,,0.3', "'' is not a number"),
    ('gps_noise=0.1,-0.3', "'-0.3' must be a number >= 0"),
    ('odom_slip=nan', "'nan' must be a number >= 0"),
    ('gps_noise=inf', "'inf' must be a number >= 0"),
    ('gps_noise=0.1,0.10', "'0.10' is given twice"),
    ('imu_faults=none,bad', "'bad' is no preset \\(one of none, realistic\\)"),
    ('gps_faults=realistic,realistic', "'realistic' is given twice"),
])
def test_parse_sweep_rejects(text: str, match: str) -> None:
    """Bad sweep syntax raises EvalError saying what is wrong."""
    with pytest.raises(EvalError, match=match):
        parse_sweep(text)


def test_every_metric_has_a_unit() -> None:
    """The figure labels every metric's axis with a unit."""
    assert set(METRIC_UNITS) == set(METRICS)


@pytest.mark.parametrize(('argv', 'match'), [
    (['--sweep', 'wind=1'], 'unknown sweep parameter'),
    (['--sweep', 'gps_noise=0.1,x'], 'not a number'),
    (['--sweep', 'gps_noise=-1'], '>= 0'),
    (['--sweep', 'gps_noise='], 'no levels'),
    (['--sweep', 'gps_noise=0.1,0.3', '--gps-noise', '0.2'], 'replaces --gps-noise'),
    (['--odom-slip', '0.01', '--sweep', 'odom_slip=0,0.02'], 'replaces --odom-slip'),
    (['--sweep', 'odom_slip=0,0.02', '--no-odometry'], 'needs the odometry'),
    (['--sweep', 'odom_slip=0.02,0.9'], r'odom_slip = 0\.9: odometry slip must be in'),
    (['--sweep', 'imu_faults=none,realistic', '--imu-faults', 'realistic'],
     'replaces --imu-faults'),
    (['--sweep', 'odom_faults=none,realistic', '--no-odometry'], 'needs the odometry'),
])
def test_cli_sweep_errors_exit_2_before_any_run(argv: list[str], match: str, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Bad --sweep: exit 2, one line on stderr, no run started, nothing written."""
    def no_run(*args: Any, **kwargs: Any) -> None:
        raise AssertionError('a run started')

    monkeypatch.setattr(sweep_module, 'evaluate', no_run)
    monkeypatch.setattr(eval_cli, 'evaluate', no_run)
    code, stdout, err = _eval([*argv, '--out', str(tmp_path / 'out')])
    assert code == 2, err
    assert err.startswith('csom eval: ') and err.count('\n') == 1, err
    assert 'Traceback' not in err
    assert re.search(match, err), err
    assert stdout == ''
    assert not (tmp_path / 'out').exists()


def test_cli_sweep_with_bags_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A sweep of recorded runs is refused (their sim options are fixed), before reading them."""
    assert cli.main(['eval', '--bags', str(tmp_path / 'missing'), '--sweep', 'gps_noise=0.1',
                     '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('csom eval: --sweep is for simulated runs') and err.count('\n') == 1


@pytest.fixture(scope='module')
def gps_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str, Path]:
    """`csom eval --sweep gps_noise=0.1,0.6 --json`, figures on: the JSON, stderr, out dir."""
    out = tmp_path_factory.mktemp('sweep')
    levels = ','.join(str(level) for level in LEVELS)
    code, stdout, err = _eval(['--sweep', f'gps_noise={levels}', '--json', '--out', str(out)])
    assert code == 0, err
    return _last_json(stdout), err, out


def test_sweep_json_shape(gps_sweep: tuple[dict[str, Any], str, Path]) -> None:
    """The last line: the levels, and one mean per level for every method and metric."""
    summary, _, _ = gps_sweep
    assert list(summary) == ['scenario', 'seeds', 'sweep', 'methods']
    assert summary['scenario'] == 'paper' and summary['seeds'] == [1]
    assert summary['sweep'] == {'gps_noise': list(LEVELS)}
    assert list(summary['methods']) == list(METHODS)
    for method, metrics in summary['methods'].items():
        assert list(metrics) == list(METRICS)
        for name, values in metrics.items():
            assert isinstance(values, list) and len(values) == len(LEVELS), (method, name)
            if name in NOT_APPLICABLE.get(method, set()):
                assert values == [None] * len(LEVELS), f'{method}.{name} should be null'
            else:  # victim_error_m, route_ratio: None when nothing matched (was reached);
                # driven_route_ratio when the path came within reach of no victim;
                # time_to_inactive_s when no decoy's node became inactive;
                # time_to_all_victims_s when some victim was never reported
                defined = name not in ('victim_error_m', 'route_ratio', 'driven_route_ratio',
                                       'time_to_inactive_s', 'time_to_all_victims_s')
                assert all(isinstance(v, float) or (v is None and not defined)
                           for v in values), (method, name, values)


@pytest.mark.parametrize('index', range(len(LEVELS)))
def test_each_level_equals_a_plain_eval_at_that_level(
        gps_sweep: tuple[dict[str, Any], str, Path], index: int, tmp_path: Path) -> None:
    """Level i of the sweep scores exactly as `csom eval --gps-noise L_i` (timing aside),
    whose JSON line keeps its own shape."""
    summary, _, _ = gps_sweep
    level = LEVELS[index]
    code, stdout, err = _eval(['--gps-noise', str(level), '--json', '--no-figures',
                               '--out', str(tmp_path / 'plain')])
    assert code == 0, err
    plain = _last_json(stdout)
    assert list(plain) == ['scenario', 'seeds', 'methods']
    for method in METHODS:
        got = {k: v[index] for k, v in summary['methods'][method].items() if k not in TIMING}
        want = {k: v for k, v in plain['methods'][method].items() if k not in TIMING}
        assert got == want, (method, level)


def test_levels_change_the_scores(gps_sweep: tuple[dict[str, Any], str, Path]) -> None:
    """The level reaches the sim: some non-timing mean differs between the two levels."""
    summary, _, _ = gps_sweep
    differ = [(m, k) for m, metrics in summary['methods'].items() for k, v in metrics.items()
              if k not in TIMING and v[0] != v[1]]
    assert differ


def test_sweep_writes_sections_runs_and_figures(
        gps_sweep: tuple[dict[str, Any], str, Path]) -> None:
    """results.md: a section per level; results.json: every run with its level; the figures."""
    summary, _, out = gps_sweep
    text = (out / 'results.md').read_text(encoding='utf-8')
    sections = [line for line in text.splitlines() if line.startswith('## ')]
    assert sections == ['## gps_noise = 0.1', '## gps_noise = 0.6']
    assert text.count('| method | victim_error_m |') == len(LEVELS)
    doc = json.loads((out / 'results.json').read_text(encoding='utf-8'))
    assert doc['sweep'] == {'gps_noise': list(LEVELS)} and doc['seeds'] == [1]
    assert doc['options']['gps_noise'] is None  # the sweep's levels replace it
    assert [(r['level'], r['seed']) for r in doc['runs']] == [(level, 1) for level in LEVELS]
    assert [s['level'] for s in doc['levels']] == list(LEVELS)
    for i, level_doc in enumerate(doc['levels']):
        for method in METHODS:
            for metric in METRICS:
                assert level_doc['summary'][method][metric]['mean'] \
                    == summary['methods'][method][metric][i]
    assert (out / 'sweep_gps_noise.png').read_bytes()[:8] == PNG
    for level in ('0.1', '0.6'):
        assert (out / f'gps_noise_{level}' / 'seed_1.png').read_bytes()[:8] == PNG
    assert not (out / 'seed_1.png').exists()


def test_sweep_reports_each_level_on_stderr(gps_sweep: tuple[dict[str, Any], str, Path]) -> None:
    """A progress line per level, before its runs."""
    _, err, _ = gps_sweep
    lines = err.splitlines()
    assert 'csom eval: gps_noise = 0.1 (1 of 2)' in lines
    assert 'csom eval: gps_noise = 0.6 (2 of 2)' in lines
    assert lines.index('csom eval: gps_noise = 0.1 (1 of 2)') \
        < lines.index('csom eval: gps_noise = 0.6 (2 of 2)')


def test_odom_slip_sweep_without_figures(tmp_path: Path) -> None:
    """`--sweep odom_slip=0.05 --no-figures`: the JSON names odom_slip, no image is written."""
    out = tmp_path / 'out'
    code, stdout, err = _eval(['--sweep', 'odom_slip=0.05', '--json', '--no-figures',
                               '--out', str(out)])
    assert code == 0, err
    summary = _last_json(stdout)
    assert summary['sweep'] == {'odom_slip': [0.05]}
    assert all(len(v) == 1 for metrics in summary['methods'].values() for v in metrics.values())
    assert sorted(p.name for p in out.iterdir()) == ['results.json', 'results.md']


def test_imu_faults_sweep_names_its_levels(tmp_path: Path) -> None:
    """`--sweep imu_faults=none,realistic`: a section and a JSON entry per preset, in order,
    and the drifting gyro's level is not the fault-free one's."""
    out = tmp_path / 'out'
    code, stdout, err = _eval(['--sweep', 'imu_faults=none,realistic', '--json', '--no-figures',
                               '--out', str(out)])
    assert code == 0, err
    summary = _last_json(stdout)
    assert summary['sweep'] == {'imu_faults': ['none', 'realistic']}
    assert '## imu_faults = none' in stdout and '## imu_faults = realistic' in stdout
    doc = json.loads((out / 'results.json').read_text())
    assert [level['level'] for level in doc['levels']] == ['none', 'realistic']
    assert {run['level'] for run in doc['runs']} == {'none', 'realistic'}
    none, drifting = summary['methods']['csom-projected']['victim_error_m']
    assert none != drifting


@pytest.fixture
def closed_figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures save_sweep_figure closes, kept for the test to look at."""
    import matplotlib.pyplot as plt

    figures: list[Any] = []
    real_close = plt.close

    def keep(fig: Any) -> None:
        figures.append(fig)
        real_close(fig)

    monkeypatch.setattr(plt, 'close', keep)
    return figures


def test_a_preset_sweep_figure_spaces_its_names(tmp_path: Path,
                                                closed_figures: list[Any]) -> None:
    """Named levels are drawn at even steps, in the order given, labelled by name."""
    save_sweep_figure(tmp_path / 'sweep.png', levels=['none', 'realistic'],
                      series={'a': {'err': [0.1, 0.2]}}, panels={'err': 'err (m)'},
                      x_label='imu_faults (preset)')
    ax = closed_figures[0].axes[0]
    assert list(ax.lines[0].get_xdata()) == [0.0, 1.0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ['none', 'realistic']


def test_sweep_figure_skips_undefined_means(tmp_path: Path,
                                            closed_figures: list[Any]) -> None:
    """A None mean is left out, a line with none is not drawn, levels are drawn ascending,
    each line keeps its colour, and both axes are labelled."""
    path = tmp_path / 'sweep.png'
    save_sweep_figure(path, levels=[0.5, 0.1, 1.0],
                      series={'a': {'err': [2.0, 1.0, None], 'ratio': [None, None, None]},
                              'b': {'err': [5.0, 4.0, 6.0], 'ratio': [1.0, 1.1, 1.2]}},
                      panels={'err': 'err (m)', 'ratio': 'ratio (ratio)'},
                      x_label='gps_noise (m)')
    assert path.read_bytes()[:8] == PNG
    err, ratio = closed_figures[0].axes[:2]
    assert [line.get_label() for line in err.lines] == ['a', 'b']
    assert list(err.lines[0].get_xdata()) == [0.1, 0.5]
    assert list(err.lines[0].get_ydata()) == [1.0, 2.0]
    assert list(err.lines[1].get_xdata()) == [0.1, 0.5, 1.0]
    assert [line.get_label() for line in ratio.lines] == ['b']
    assert ratio.lines[0].get_color() == err.lines[1].get_color()
    assert err.get_xlabel() == 'gps_noise (m)' and err.get_ylabel() == 'err (m)'
    assert not closed_figures[0].axes[2].get_visible()  # 2 panels on a 4-wide row
