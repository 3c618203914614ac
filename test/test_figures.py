"""The figures of `csom replay` and `csom eval`: what they are drawn over, flag and are called."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from csom_mapper.evaluation import recorded, scoring, simulated, spec
from csom_mapper.evaluation.baselines import train_som_baseline
from csom_mapper.evaluation.figures import run_title, seed_figure
from csom_mapper.evaluation.metrics import THROUGH_WALL_M as METRIC_THRESHOLD
from csom_mapper.formats.plotting import (
    GID_ENTRANCE,
    GID_RAW_PATH,
    GID_THROUGH_WALL,
    GID_TRUE_PATH,
    GID_VICTIM_ID,
)
from csom_mapper.pipeline.figures import replay_figure
from csom_mapper.pipeline.replay import ReplayConfig, load_params_file, replay
from csom_mapper.pipeline.session import SessionOptions
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate
from msg_defs.sim_messages import DEFAULT_DATUM
from sim_bridge.ground_truth import THROUGH_WALL_M, GroundTruth
from sim_bridge.world import load_world

CONFIG = Path(__file__).resolve().parents[1] / 'config'
#: The raw GPS pipeline (csom-raw: no fused pose, no obstacle evidence): many edges through
#: walls, so red is tested.
RAW = {'params': dict(spec.RAW_CHANGES), 'session': SessionOptions(pose_source='gps')}


def _by_gid(ax: Any, gid: str) -> list[Any]:
    return ax.findobj(lambda a: a.get_gid() == gid)


def _key(p: Any) -> tuple[float, float]:
    return round(float(p[0]), 6), round(float(p[1]), 6)


def _red(ax: Any) -> set[tuple[tuple[float, float], ...]]:
    return {tuple(sorted(map(_key, seg))) for c in _by_gid(ax, GID_THROUGH_WALL)
            for seg in c.get_segments()}


def _through_walls(som: Any, gt: GroundTruth) -> set[tuple[tuple[float, float], ...]]:
    """Trusted edges more than THROUGH_WALL_M inside obstacles, computed here on their own."""
    pos = {n.id: n.position[:2] for n in som.nodes}
    return {tuple(sorted((_key(pos[e.a]), _key(pos[e.b])))) for e in som.trusted_edges()
            if gt.segment_inside_length(pos[e.a], pos[e.b]) > THROUGH_WALL_M}


def _inputs(report: dict[str, Any]) -> dict[str, str]:
    return {topic: channel for channel, topics in report['inputs'].items() for topic in topics}


def test_the_figures_flag_by_the_metrics_threshold() -> None:
    """One threshold: a wall crossed square-on is through it, a stretch in free space is not."""
    assert METRIC_THRESHOLD is THROUGH_WALL_M
    gt = GroundTruth(load_world('paper'))
    assert gt.through_wall((1.0, 1.0), (1.0, 2.0))   # the wall along y = 1.5
    assert not gt.through_wall((0.0, 0.2), (0.0, 1.0))


@pytest.fixture(scope='module')
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20 s paper-world run of `csom simulate` (seed 2, GPS 0.3 m)."""
    run = tmp_path_factory.mktemp('figs') / 'paper_s2'
    simulate(run, SimulateOptions(duration=20.0, seed=2, gps_noise=0.3))
    return run


def test_replay_figure_of_a_simulated_run(sim_run: Path, tmp_path: Path) -> None:
    """Over the world and the true path; red = the edges through walls; titled by the run."""
    result = replay(sim_run / BAG_DIR, tmp_path, ReplayConfig(**RAW))  # writes map.png too
    assert (tmp_path / 'map.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    som = result.session.som
    fig = replay_figure(som, sim_run / BAG_DIR, inputs=_inputs(result.report),
                        pose_source='gps', free_space_from=result.report['free_space_from'])
    (ax,) = fig.axes
    title = ax.get_title()
    assert title.startswith('replay of paper_s2 (paper world, seed 2, GPS 0.3 m uniform, '
                            'faults none, odometry on)\npose gps, free space from ir, '
                            'victims projected\n')
    want = _through_walls(som, GroundTruth(load_world(sim_run / 'world.yaml')))
    assert want and _red(ax) == want
    assert f'through walls: {len(want)}' in title
    assert _by_gid(ax, GID_TRUE_PATH) and not _by_gid(ax, GID_RAW_PATH)
    assert ax.get_xlabel().startswith('east') and ax.get_ylabel().startswith('north')


@pytest.fixture(scope='module')
def realbags(shared_data: Path) -> Path:
    """The folder of real rosbag2 recordings (read only)."""
    return shared_data / 'realbags'


def test_replay_figure_of_a_real_gps_bag(realbags: Path) -> None:
    """No ground truth: the raw fixes faint beneath, in the map's ENU frame; named by the bag."""
    bag = realbags / 'gps_nav_ws_bag_navsatfix'
    result = replay(bag, None, load_params_file(CONFIG / 'gps_route.yaml', ReplayConfig()))
    som = result.session.som
    fig = replay_figure(som, bag, inputs=_inputs(result.report), pose_source='gps',
                        free_space_from=result.report['free_space_from'])
    (ax,) = fig.axes
    assert ax.get_title().startswith('replay of bag gps_nav_ws_bag_navsatfix (recorded '
                                     'sensors)\npose gps, free space from pose')
    assert 'through walls' not in ax.get_title() and not _by_gid(ax, GID_THROUGH_WALL)
    (raw,) = _by_gid(ax, GID_RAW_PATH)
    xy = raw.get_xydata()
    assert len(xy) == result.report['used']['gps'] == 107
    assert math.hypot(*xy[0]) < 1e-6  # the first fix is the datum: the entrance
    for n in som.nodes:  # every waypoint sits on the driven route
        assert np.min(np.hypot(*(xy - n.position[:2]).T)) < 3.0
    assert raw.get_alpha() <= 0.5
    assert 'raw GPS fixes (/gps)' in [t.get_text() for t in ax.get_legend().get_texts()]


def test_replay_figure_of_an_odometry_bag_is_in_odom(realbags: Path) -> None:
    """The e-puck maps on odometry: its axes are x and y of 'odom', its raw path odometry."""
    bag = realbags / 'webots_epuck_range'
    result = replay(bag, None, load_params_file(CONFIG / 'epuck.yaml', ReplayConfig()))
    fig = replay_figure(result.session.som, bag, inputs=_inputs(result.report),
                        pose_source='odometry', free_space_from='ir')
    (ax,) = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ('x (m, frame odom)', 'y (m, frame odom)')
    (raw,) = _by_gid(ax, GID_RAW_PATH)
    assert len(raw.get_xydata()) == result.report['used']['odometry']


@pytest.fixture(scope='module')
def eval_maps() -> dict[str, Any]:
    """A 30 s paper run (seed 1) mapped in both victim modes by the raw pipeline, scored."""
    options = spec.EvalOptions(duration=30.0, gps_noise=0.3)
    world = simulated.make_world('paper', 1)
    messages, path, _ = simulated.simulate(world, options, 1)
    names = ('csom-robot', 'csom-projected')
    params = [options.params.replace(victim_position_mode=mode, **spec.RAW_CHANGES)
              for mode in ('robot', 'projected')]
    soms = scoring.map_messages(((m.topic, m.msg) for m in messages), params,
                                datum=DEFAULT_DATUM, pose_sources=['gps', 'gps'])
    gt = GroundTruth(world)
    true_lengths = scoring.true_route_lengths(world, gt)
    driven = scoring.driven_route_ratio(world, gt, path, options, true_lengths)
    methods = {name: scoring.score_csom(som, world, gt, path, options,
                                        true_lengths=true_lengths, driven=driven)
               for name, som in zip(names, soms, strict=True)}
    samples = np.array(soms[0].victim_samples).reshape(-1, 2)
    neurons = train_som_baseline(samples, epochs=5, seed=1)
    methods['som'] = scoring.score_points(neurons, None, world, gt, 0.0, len(samples), options)
    return {'world': world, 'gt': gt, 'maps': dict(zip(names, soms, strict=True)),
            'neurons': neurons.tolist(), 'methods': methods, 'trajectory': path[::10],
            'options': options}


def test_eval_figure_has_three_panels_and_the_metrics_red_edges(eval_maps: dict[str, Any]
                                                                ) -> None:
    """SOM, CSOM robot, CSOM projected; each CSOM panel's red edges are what its score counts."""
    fig = seed_figure(**eval_maps, label=1, info={},
                      pose_sources={'csom-robot': 'gps', 'csom-projected': 'gps'})
    a, b, c = fig.axes
    assert fig.get_suptitle() == 'paper world, seed 1: GPS 0.3 m uniform, faults none, odometry on'
    assert a.get_title().startswith('(a) SOM, 5x5, 100 epochs: ')
    assert b.get_title().startswith("(b) CSOM, the paper's mode, one pass: ")
    assert 'pose gps, victims robot' in b.get_title()
    assert c.get_title().startswith('(c) CSOM, the default mode, one pass: ')
    assert 'pose gps, victims projected' in c.get_title()
    drawn = [len(s.get_offsets()) for s in a.collections if s.get_label().startswith('SOM')]
    assert drawn == [len(eval_maps['neurons'])]
    total = 0
    for ax, name in ((b, 'csom-robot'), (c, 'csom-projected')):
        som = eval_maps['maps'][name]
        red = _red(ax)
        assert red == _through_walls(som, eval_maps['gt'])
        assert len(red) == eval_maps['methods'][name]['edges_through_walls']
        total += len(red)
        ids = {t.get_text() for t in _by_gid(ax, GID_VICTIM_ID)}
        assert ids == {f'v{n.id}' for n in som.nodes if n.kind.value == 'victim'}
    assert total > 0
    for ax in (a, b, c):
        assert len(_by_gid(ax, GID_ENTRANCE)) == 1


def test_recorded_run_title_names_the_folder_and_its_noise(sim_run: Path) -> None:
    """A `csom eval --bags` figure names the run folder and the noise it was recorded with."""
    run = recorded.load_bag_run(sim_run)
    info = {'run_dir': run.run_dir, 'run_seed': run.seed, 'run_options': run.run_info['options']}
    title = run_title(spec.EvalOptions(scenario='bags'), load_world(run.world_file), 0, info)
    assert title == ('recorded run paper_s2 (paper world, seed 2): GPS 0.3 m uniform, '
                     'faults none, odometry on')
