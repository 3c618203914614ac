"""`csom eval`'s seed_<n>.png: the SOM, the CSOM in robot mode and the CSOM projected.

Three panels over the same ground truth and true trajectory, like the paper's Fig. 3 with
the project's default mode added: (a) the SOM's neurons, (b) csom-robot (the paper's mode),
(c) csom-projected (the default). Each CSOM panel draws in red exactly the edges its
`edges_through_walls` score counts (`csom_mapper.pipeline.figures.walls_crossed`). The
title names the run: the world and seed, or the recorded run's folder and seed, and how it
was sensed (GPS noise, its model, faults, odometry).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.plotting import Panel, comparison_figure, save_figure
from csom_mapper.pipeline.figures import mode_text, noise_text, walls_crossed
from sim_bridge.sensors import GpsConfig

if TYPE_CHECKING:  # annotations only
    from matplotlib.figure import Figure

    from csom_mapper.evaluation.spec import EvalOptions
    from sim_bridge.ground_truth import GroundTruth
    from sim_bridge.world import WorldSpec

__all__ = ['PANELS', 'run_title', 'save_seed_figure', 'seed_figure']

#: The CSOM methods drawn after the SOM, and how their panels call them.
PANELS = (('csom-robot', "(b) CSOM, the paper's mode"),
          ('csom-projected', '(c) CSOM, the default mode'))


def _count(value: float | None) -> str:
    return '—' if value is None else f'{value:.0f}'


def run_title(options: EvalOptions, world: WorldSpec, label: int,
              info: Mapping[str, Any]) -> str:
    """'paper world, seed 3: GPS 0.3 m uniform, ...'; a recorded run by its folder and seed."""
    recorded = info.get('run_options')
    if isinstance(recorded, Mapping) and 'run_dir' in info:
        try:
            sensed = noise_text(gps_noise=float(recorded['gps_noise']),
                                gps_model=str(recorded['gps_model']),
                                gps_faults=str(recorded['gps_faults']),
                                odometry=bool(recorded['odometry']))
        except (KeyError, TypeError, ValueError):  # an older run.json: name what is known
            sensed = 'sensors as recorded'
        seed = info.get('run_seed')
        return (f'recorded run {Path(str(info["run_dir"])).name} ({world.name} world, '
                f'seed {label if seed is None else seed}): {sensed}')
    noise = GpsConfig().horizontal if options.gps_noise is None else options.gps_noise
    sensed = noise_text(gps_noise=noise, gps_model=options.gps_model,
                        gps_faults=options.gps_faults, odometry=options.odometry)
    return f'{world.name} world, seed {label}: {sensed}'


def seed_figure(*, world: WorldSpec, gt: GroundTruth, maps: Mapping[str, ConstructiveSOM],
                neurons: Sequence[Sequence[float]],
                methods: Mapping[str, Mapping[str, float | None]],
                trajectory: Sequence[Sequence[float]], options: EvalOptions, label: int,
                info: Mapping[str, Any], pose_sources: Mapping[str, str]) -> Figure:
    """One run's three panels (module docstring); `pose_sources` gives each CSOM method's
    pose source, named in its panel with the map's victim mode."""
    panels = [Panel(f'(a) SOM, 5x5, {options.epochs} epochs: '
                    f'{_count(methods["som"]["false_victims"])} false victim nodes\n'
                    'every neuron a victim node, no graph', points=neurons)]
    for name, heading in PANELS:
        som = maps[name]
        mode = mode_text(pose_source=pose_sources[name],
                         victim_mode=som.params.victim_position_mode)
        panels.append(Panel(f'{heading}, one pass: '
                            f'{_count(methods[name]["false_victims"])} false victim nodes\n'
                            f'{mode}', som=som, through_walls=walls_crossed(som, gt)))
    return comparison_figure(panels, world=world, trajectory=trajectory,
                             title=run_title(options, world, label, info))


def save_seed_figure(path: str | Path, **run: Any) -> None:
    """`seed_figure(**run)`, written to `path`."""
    save_figure(seed_figure(**run), path)
