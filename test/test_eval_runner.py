"""`csom eval`: seeds syntax, the JSON shape, the paper's SOM setting, determinism, bad input."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from csom_mapper import cli
from csom_mapper.cli.eval import parse_params
from csom_mapper.evaluation import runner, scoring
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.recorded import evaluate_bag_run, load_bag_run
from csom_mapper.evaluation.simulated import evaluate_seed
from csom_mapper.evaluation.spec import (
    METHODS,
    METRICS,
    TIMING,
    EvalOptions,
    parse_seeds,
)
from sim_bridge.world import load_world, save_world

pytestmark = pytest.mark.slow

# A short run on the paper world: the robot passes the first victim within ~25 s.
SHORT = 30.0
NOT_APPLICABLE = {
    'som': {'coverage', 'invalid_edges', 'edges_through_walls', 'components', 'reachable',
            'route_ratio', 'driven_route_ratio', 'time_to_inactive_s', 'time_to_all_victims_s'},
    'gng': {'coverage', 'components', 'reachable', 'route_ratio', 'driven_route_ratio',
            'time_to_inactive_s', 'time_to_all_victims_s'},
}


@pytest.mark.parametrize(('text', 'seeds'), [
    ('0-9', list(range(10))),
    ('0,2,5', [0, 2, 5]),
    ('3', [3]),
    (' 0-2, 7 ', [0, 1, 2, 7]),
    ('4,4,2-4', [4, 2, 3]),
])
def test_parse_seeds(text: str, seeds: list[int]) -> None:
    """Ranges are inclusive, lists keep their order, duplicates are dropped."""
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(('text', 'match'), [
    ('9-0', 'backwards'),
    ('a', 'bad seeds'),
    ('1,,2', 'bad seeds'),
    ('-3', 'bad seeds'),
    ('0-1-2', 'bad seeds'),
    ('0-99999', 'too many'),
])
def test_parse_seeds_rejects(text: str, match: str) -> None:
    """Bad seed syntax raises EvalError with a message that says what to write."""
    with pytest.raises(EvalError, match=match):
        parse_seeds(text)


def test_options_reject_unknown_scenario() -> None:
    """An unknown scenario names the known ones."""
    with pytest.raises(EvalError, match='paper, small, medium, large'):
        EvalOptions(scenario='moon')


def test_cli_bad_input_is_a_message_not_a_traceback(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """Unknown scenario or bad seeds: exit 2, one line on stderr, nothing written."""
    for argv in (['eval', '--scenario', 'moon', '--seeds', '0'],
                 ['eval', '--seeds', '5-1'],
                 ['eval', '--seeds', '0', '--match-radius', '-1']):
        assert cli.main([*argv, '--out', str(tmp_path / 'out')]) == 2
        err = capsys.readouterr().err
        assert err.startswith('csom eval: ') and 'Traceback' not in err
    assert not (tmp_path / 'out').exists()


@pytest.fixture(scope='module')
def short_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """`csom eval --seeds 1 --duration 30 --json` on the paper world: stdout and out dir."""
    out = tmp_path_factory.mktemp('eval')
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = cli.main(['eval', '--scenario', 'paper', '--seeds', '1', '--duration', str(SHORT),
                         '--json', '--out', str(out), '--jobs', '1'])
    assert code == 0
    return stdout.getvalue(), out


def test_eval_json_shape_and_nulls(short_run: tuple[str, Path]) -> None:
    """The last line is the summary: every method, every metric, null exactly where n/a."""
    stdout, _ = short_run
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary['scenario'] == 'paper' and summary['seeds'] == [1]
    assert list(summary['methods']) == list(METHODS)
    for method, metrics in summary['methods'].items():
        assert list(metrics) == list(METRICS)
        for name, value in metrics.items():
            if name in NOT_APPLICABLE.get(method, set()):
                assert value is None, f'{method}.{name} should be null'
            elif name == 'time_to_all_victims_s':
                # 30 s pass two of the five victims: never all of them
                assert value is None, f'{method}.{name} = {value!r}'
            elif name not in ('victim_error_m', 'time_to_inactive_s'):
                # victim_error_m is None only when nothing matched; time_to_inactive_s when
                # no decoy's node became inactive (the paper world has no decoys)
                assert isinstance(value, float), f'{method}.{name} = {value!r}'
    # 30 s pass two of the five victims: every method finds those two (robot mode one: its
    # nodes stand where the robot saw them from); the SOM's other 23 neurons are false victims
    recall = {m: summary['methods'][m]['recall'] for m in METHODS}
    assert recall == {**dict.fromkeys(METHODS, 0.4), 'csom-robot': 0.2}
    assert summary['methods']['som']['false_victims'] == 23.0
    assert summary['methods']['csom-projected']['false_victims'] == 0.0


def test_eval_writes_table_json_and_figure(short_run: tuple[str, Path]) -> None:
    """results.md holds the table, results.json the per-seed values, seed_1.png the figure."""
    stdout, out = short_run
    table = (out / 'results.md').read_text(encoding='utf-8')
    assert all(f'| {m} |' in table for m in METHODS)
    assert '| method | victim_error_m |' in stdout
    doc = json.loads((out / 'results.json').read_text(encoding='utf-8'))
    assert [r['seed'] for r in doc['runs']] == [1]
    run = doc['runs'][0]
    assert set(run['methods']) == set(METHODS)
    assert run['info']['som_neurons'] == 25 and run['info']['som_epochs'] == 100
    assert doc['summary']['som']['coverage'] == {'mean': None, 'std': None, 'n': 0}
    assert (out / 'seed_1.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_som_baseline_in_runner_is_the_papers_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    """The runner trains MiniSom 5x5 for 100 epochs on the CSOM's victim samples."""
    calls: list[dict[str, Any]] = []
    real = scoring.train_som_baseline

    def spy(samples: np.ndarray, **kw: Any) -> np.ndarray:
        calls.append({'n': len(samples), **kw})
        weights = real(samples, **kw)
        calls[-1]['shape'] = weights.shape
        return weights

    monkeypatch.setattr(scoring, 'train_som_baseline', spy)
    result = evaluate_seed(EvalOptions(duration=SHORT), 1)
    assert len(calls) == 1
    assert calls[0]['epochs'] == 100 and calls[0]['shape'] == (25, 2)
    assert calls[0]['n'] == result.info['victim_samples'] > 0
    # two victims seen in 30 s: one neuron matches each, the other 23 are false victims
    assert result.methods['som']['recall'] == 0.4
    assert result.methods['som']['false_victims'] == 23.0


def test_results_are_deterministic_for_a_seed() -> None:
    """The same seed gives the same scores (timing aside), a different seed other ones."""
    def scores(seed: int) -> dict[str, dict[str, float | None]]:
        res = evaluate_seed(EvalOptions(duration=SHORT), seed)
        return {m: {k: v for k, v in vals.items() if k not in TIMING}
                for m, vals in res.methods.items()}

    first = scores(3)
    assert first == scores(3)
    assert first != scores(4)


# --------------------------------------------------------------------------- --bags

BAG_SECONDS = 20.0


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`csom simulate --seed 1 --duration 20` on the paper world: the run folder."""
    from csom_mapper.pipeline.simulate import SimulateOptions, simulate

    run = tmp_path_factory.mktemp('recorded') / 'r'
    simulate(run, SimulateOptions(duration=BAG_SECONDS, seed=1))
    return run


def test_eval_bags_cli_json_and_files(recorded_run: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    """`csom eval --bags RUN_DIR --json`: scenario 'bags', the run.json seed, four methods."""
    out = tmp_path / 'out'
    assert cli.main(['eval', '--bags', str(recorded_run), '--json', '--out', str(out),
                     '--jobs', '1']) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary['scenario'] == 'bags' and summary['seeds'] == [1]
    assert list(summary['methods']) == list(METHODS)
    for method, metrics in summary['methods'].items():
        assert list(metrics) == list(METRICS)
        for name in NOT_APPLICABLE.get(method, set()):
            assert metrics[name] is None, f'{method}.{name} should be null'
    doc = json.loads((out / 'results.json').read_text(encoding='utf-8'))
    assert doc['scenario'] == 'bags' and doc['seeds'] == [1]
    assert doc['runs'][0]['info']['run_dir'] == str(recorded_run)
    assert doc['runs'][0]['info']['messages_read'] > 0
    assert doc['runs'][0]['info']['run_options']['duration'] == BAG_SECONDS
    assert all(f'| {m} |' in (out / 'results.md').read_text(encoding='utf-8') for m in METHODS)
    assert (out / 'seed_1.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_bag_path_scores_equal_the_simulated_path(recorded_run: Path) -> None:
    """The bag of a run and the simulated eval of the same seed and duration score alike.

    Same world, seed, sim options and datum give the same messages; read back from the bag
    they map to the same CSOMs (both modes) and hence the same SOM/GNG samples: every
    metric but the timings is equal, exactly.
    """
    options = EvalOptions(duration=BAG_SECONDS)
    simulated = evaluate_seed(options, 1)
    recorded = evaluate_bag_run(options, load_bag_run(recorded_run), 1)
    assert recorded.seed == simulated.seed == 1
    for method in METHODS:
        want = {k: v for k, v in simulated.methods[method].items() if k not in TIMING}
        got = {k: v for k, v in recorded.methods[method].items() if k not in TIMING}
        assert got == want, method
    for key in ('victim_samples', 'csom_observations', 'csom_nodes', 'csom_edges',
                'victim_nodes', 'sim_s', 'path_completed'):
        assert recorded.info[key] == simulated.info[key], key


def test_eval_bags_in_parallel_names_duplicate_seeds_by_index(recorded_run: Path) -> None:
    """Two workers over the same run twice: two equal results, named 0 and 1 (seeds clash)."""
    run = load_bag_run(recorded_run)
    results = runner.evaluate_bags(EvalOptions(), [run, run], workers=2)
    assert [r.seed for r in results] == [0, 1]
    first, second = ({m: {k: v for k, v in vals.items() if k not in TIMING}
                      for m, vals in r.methods.items()} for r in results)
    assert first == second


def test_eval_bags_errors_are_one_line(recorded_run: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """No run.json or world.yaml: exit 2; an unreadable bag: exit 1; never a traceback."""
    import shutil

    def run_eval(folder: Path) -> tuple[int, str]:
        code = cli.main(['eval', '--bags', str(folder), '--out', str(tmp_path / 'out'),
                         '--jobs', '1', '--no-figures'])
        return code, capsys.readouterr().err

    for missing, code in (('run.json', 2), ('world.yaml', 2), ('bag', 1)):
        folder = tmp_path / f'no_{missing}'
        shutil.copytree(recorded_run, folder)
        target = folder / missing
        shutil.rmtree(target) if target.is_dir() else target.unlink()
        got, err = run_eval(folder)
        assert got == code, (missing, err)
        assert err.startswith('csom eval: ') and err.count('\n') == 1, err
        assert 'Traceback' not in err
    corrupt = tmp_path / 'corrupt'
    shutil.copytree(recorded_run, corrupt)
    mcap = next((corrupt / 'bag').glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 3])
    got, err = run_eval(corrupt)
    assert got == 1 and err.startswith('csom eval: ') and 'Traceback' not in err, err
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('other', [['--scenario', 'paper'], ['--seeds', '0']])
def test_bags_excludes_scenario_and_seeds(other: list[str],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """--bags with --scenario or --seeds, in either order, is an argparse error (exit 2)."""
    for argv in (['eval', '--bags', 'r', *other], ['eval', *other, '--bags', 'r']):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
        assert 'not allowed with argument' in capsys.readouterr().err


@pytest.mark.parametrize('key', ['world_file', 'bag'])
@pytest.mark.parametrize('name', ['../elsewhere/world.yaml', '/etc/hostname', 'sub/../../x', 7])
def test_a_run_folder_names_only_files_inside_it(tmp_path: Path, key: str, name: object) -> None:
    """run.json is data: a world_file or bag that points out of the run folder is an
    EvalError, before anything there is read (it used to be loaded from wherever)."""
    save_world(load_world('paper'), tmp_path / 'elsewhere' / 'world.yaml')
    run = tmp_path / 'run'
    save_world(load_world('paper'), run / 'world.yaml')
    (run / 'run.json').write_text(json.dumps({'seed': 0, key: name,
                                              'trajectory': [[0.0, 0.0, 0.0], [0.1, 0.1, 0.0]]}))
    with pytest.raises(EvalError, match=f'{key} .* must name a file inside the run'):
        load_bag_run(run)


# --------------------------------------------------------------------------- --methods, --param

def test_methods_subset_scores_what_the_full_run_scores(short_run: tuple[str, Path],
                                                        tmp_path: Path) -> None:
    """--methods csom-projected,gng scores those two exactly as the full run does (timing
    aside), in METHODS order, and lists only them in the table and the JSON line."""
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = cli.main(['eval', '--scenario', 'paper', '--seeds', '1', '--duration', str(SHORT),
                         '--json', '--out', str(tmp_path), '--jobs', '1', '--no-figures',
                         '--methods', 'gng,csom-projected'])
    assert code == 0
    full = json.loads(short_run[0].strip().splitlines()[-1])['methods']
    part = json.loads(stdout.getvalue().strip().splitlines()[-1])['methods']
    assert list(part) == ['csom-projected', 'gng']
    for method, metrics in part.items():
        assert {k: v for k, v in metrics.items() if k not in TIMING} == \
            {k: v for k, v in full[method].items() if k not in TIMING}
    table = (tmp_path / 'results.md').read_text(encoding='utf-8')
    assert '| csom-projected |' in table and '| gng |' in table and '| som |' not in table


def test_param_overrides_reach_the_map_and_the_session() -> None:
    """A CSOM parameter and a session setting given to the options change the map: with the
    obstacle grid off the map has no obstacle evidence, with the IMU read as an absolute
    heading the fused pose differs; the defaults are untouched."""
    def run(**changes: Any) -> tuple[dict[str, Any], dict[str, float | None]]:
        options = EvalOptions(duration=SHORT, methods=('csom-projected',), **changes)
        result = evaluate_seed(options, 1)
        scores = result.methods['csom-projected']
        return result.info, {k: v for k, v in scores.items() if k not in TIMING}

    base, base_scores = run()
    no_grid, _ = run(params=EvalOptions().params.replace(obstacle_cell=0.0))
    _, absolute = run(session={'imu_mode': 'absolute'})
    assert list(base['csom_nodes']) == ['csom-projected']
    assert (base['csom_nodes'], base['csom_edges']) != (no_grid['csom_nodes'],
                                                        no_grid['csom_edges'])
    assert absolute != base_scores  # victim error and route ratio move with the heading


@pytest.mark.parametrize(('argv', 'match'), [
    (['--methods', 'csom,gng'], "unknown method 'csom'"),
    (['--methods', ','], 'no methods given'),
    (['--param', 'obstacle_cel=0'], "did you mean 'obstacle_cell'"),
    (['--param', 'obstacle_cell'], 'write NAME=VALUE'),
    (['--param', 'obstacle_cell=-1'], 'obstacle_cell must be'),
    (['--param', 'imu_mode=sideways'], 'imu_mode must be'),
    (['--param', 'pose_source=gps'], 'chosen by the evaluation'),
    (['--param', 'victim_position_mode=robot'], 'each CSOM method has its own'),
    (['--param', 'marker_rate=2'], 'not a CSOM parameter or session setting'),
])
def test_bad_methods_and_params_are_one_line(argv: list[str], match: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A bad --methods or --param exits 2 with one line naming it, before any run."""
    assert cli.main(['eval', '--seeds', '0', '--out', str(tmp_path / 'out'), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith('csom eval: ') and match in err and 'Traceback' not in err
    assert not (tmp_path / 'out').exists()


def test_param_values_read_as_yaml_numbers_and_exponents() -> None:
    """--param values are YAML, and a number in exponent form without a dot ('1e-5', a
    string to YAML 1.1) is a number too; a word stays a word."""
    params, session = parse_params(['gyro_bias_walk=1e-5', 'gps_bias_tau=60',
                                    'imu_mode=absolute', 'min_edge_evidence=2'])
    assert session == {'gyro_bias_walk': 1e-5, 'gps_bias_tau': 60, 'imu_mode': 'absolute'}
    assert params.min_edge_evidence == 2
