"""`csom eval --sweep`: every method at each level of one simulation option, same seeds.

`--sweep gps_noise=0.1,0.3,0.5,1.0` runs the whole evaluation (`runner.evaluate`) once per
level with that option set to the level, so each level sees the same seeds, worlds and
scripted path, and only the option differs. Decisions made here:

- Parameters: `gps_noise` (m; +-scale for the uniform model, sigma for the gaussian one, as
  --gps-noise) and `odom_slip` (a fraction of each wheel's travel, as --odom-slip), and the
  fault presets `gps_faults`, `odom_faults` and `imu_faults` (as --gps-faults, --odom-faults,
  --imu-faults: `--sweep imu_faults=none,realistic`), and `magnetometer` (none, on: a 9-axis
  IMU's heading disturbed near steel, sim_bridge.magnetometer; a sweep alone sets it). Their
  table is `SWEEP_PARAMS`; another option is one more row.
- Levels: numbers >= 0 (finite) or, for a preset, its names; at least one, no level twice;
  they run in the order given. The figure draws numbers in ascending order, presets in the
  order given.
- A sweep replaces the single option: `--sweep gps_noise=...` with `--gps-noise` (or a preset
  sweep with its preset set to other than 'none') is refused, and so is a sweep of recorded
  runs (`--bags`: their sim options are fixed).
- Output: `sweep_document` is results.json (every run with its level, each level's summary),
  `sweep_json` the `--json` line (one mean per level), `sweep_series` the figure's data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Final, NamedTuple

from csom_mapper.evaluation.cluster import Cluster
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.runner import evaluate
from csom_mapper.evaluation.simulated import sim_config
from csom_mapper.evaluation.spec import (
    GPS_FAULTS,
    IMU_FAULTS,
    MAGNETOMETERS,
    METRICS,
    ODOM_FAULTS,
    EvalOptions,
    SeedResult,
)
from csom_mapper.evaluation.table import results_document

__all__ = [
    'METRIC_UNITS',
    'SWEEP_PARAMS',
    'Level',
    'Sweep',
    'SweepParam',
    'check_sweep',
    'evaluate_sweep',
    'level_dir',
    'level_options',
    'level_text',
    'parse_sweep',
    'sweep_document',
    'sweep_json',
    'sweep_series',
]


class SweepParam(NamedTuple):
    """An option a sweep can vary: its EvalOptions field, single-value flag and unit, and
    for a preset its names (empty: the levels are numbers)."""

    field: str
    option: str
    unit: str
    presets: tuple[str, ...] = ()


SWEEP_PARAMS: Final[dict[str, SweepParam]] = {
    'gps_noise': SweepParam('gps_noise', '--gps-noise', 'm'),
    'odom_slip': SweepParam('odom_slip', '--odom-slip', 'fraction'),
    'gps_faults': SweepParam('gps_faults', '--gps-faults', 'preset', GPS_FAULTS),
    'odom_faults': SweepParam('odom_faults', '--odom-faults', 'preset', ODOM_FAULTS),
    'imu_faults': SweepParam('imu_faults', '--imu-faults', 'preset', IMU_FAULTS),
    'magnetometer': SweepParam('magnetometer', '--sweep magnetometer', 'preset', MAGNETOMETERS),
}
#: A sweep level: a number, or a preset's name.
Level = float | str

#: The unit of each metric, for the figure's axes.
METRIC_UNITS: Final[dict[str, str]] = {
    'victim_error_m': 'm', 'recall': 'fraction', 'false_victims': 'count',
    'decoys_reported': 'count', 'missed_persons': 'count',
    'time_to_inactive_s': 's',
    'time_to_all_victims_s': 's',
    'coverage': 'fraction', 'invalid_edges': 'count', 'edges_through_walls': 'count',
    'nodes_in_obstacles': 'count', 'components': 'count', 'reachable': 'fraction',
    'route_ratio': 'ratio', 'driven_route_ratio': 'ratio', 'us_per_obs': 'µs', 'train_s': 's',
}

Summary = dict[str, dict[str, dict[str, float | int | None]]]


class Sweep(NamedTuple):
    """A parsed `--sweep NAME=L1,L2,...`: the parameter's name and its levels."""

    name: str
    levels: tuple[Level, ...]

    @property
    def param(self) -> SweepParam:
        """The parameter's field, flag and unit."""
        return SWEEP_PARAMS[self.name]


def parse_sweep(text: str) -> Sweep:
    """'gps_noise=0.1,0.3' -> Sweep('gps_noise', (0.1, 0.3)); EvalError says what to write."""
    usage = f"write NAME=L1,L2,... with NAME one of {', '.join(SWEEP_PARAMS)}"
    name, sep, rest = str(text).partition('=')
    name = name.strip()
    if not sep:
        raise EvalError(f'bad sweep {text!r}: {usage}')
    if name not in SWEEP_PARAMS:
        raise EvalError(f'unknown sweep parameter {name!r}: {usage}')
    parts = [part.strip() for part in rest.split(',')]
    if parts == ['']:
        raise EvalError(f'sweep {name}: no levels ({usage})')
    presets = SWEEP_PARAMS[name].presets
    if presets:
        for part in parts:
            if part not in presets:
                raise EvalError(f'sweep {name}: level {part!r} is no preset (one of '
                                f'{", ".join(presets)})')
            if parts.count(part) > 1:
                raise EvalError(f'sweep {name}: level {part!r} is given twice')
        return Sweep(name, tuple(parts))
    levels: list[Level] = []
    for part in parts:
        try:
            level = float(part)
        except ValueError:
            raise EvalError(f'sweep {name}: level {part!r} is not a number') from None
        if not math.isfinite(level) or level < 0:
            raise EvalError(f'sweep {name}: level {part!r} must be a number >= 0')
        if level in levels:
            raise EvalError(f'sweep {name}: level {part!r} is given twice')
        levels.append(level)
    return Sweep(name, tuple(levels))


def level_text(level: Level) -> str:
    """A level as the tables, folders and progress lines name it: 0.3, 1, 0.05, realistic."""
    return level if isinstance(level, str) else f'{level:g}'


def level_dir(sweep: Sweep, level: Level) -> str:
    """The folder of one level's seed figures: 'gps_noise_0.3'."""
    return f'{sweep.name}_{level_text(level)}'


def level_options(options: EvalOptions, sweep: Sweep, level: Level) -> EvalOptions:
    """The options of one level: `options` with the swept field set to `level`."""
    changes: dict[str, Any] = {sweep.param.field: level}
    return replace(options, **changes)


def check_sweep(options: EvalOptions, sweep: Sweep) -> None:
    """Refuse, before any run, what a level would fail on: the single option given too,
    odometry slip without odometry, a level the options or the sim refuse (EvalError,
    SimConfigError: ValueErrors)."""
    param = sweep.param
    unset = 'none' if param.presets else None
    if getattr(options, param.field) != unset:
        raise EvalError(f'--sweep {sweep.name} replaces {param.option}: give one of the two')
    if sweep.name in ('odom_slip', 'odom_faults') and not options.odometry:
        raise EvalError(f'--sweep {sweep.name} needs the odometry (drop --no-odometry)')
    for level in sweep.levels:
        try:
            sim_config(level_options(options, sweep, level))
        except ValueError as exc:
            raise EvalError(f'sweep {sweep.name} = {level_text(level)}: {exc}') from None


def evaluate_sweep(options: EvalOptions, sweep: Sweep, seeds: Sequence[int], *,
                   out_dir: str | Path | None = None, workers: int = 1,
                   progress: Callable[[int, int, SeedResult], None] | None = None,
                   on_level: Callable[[int, Level], None] | None = None,
                   cluster: Cluster | None = None) -> list[list[SeedResult]]:
    """`evaluate` at every level, in order: one result list (by seed) per level.

    `on_level(i, level)` is called before level i (0-based) starts; `progress` is passed on
    to each level's `evaluate`. Each level's seed figures go to out_dir/NAME_LEVEL/.
    """
    check_sweep(options, sweep)
    out: list[list[SeedResult]] = []
    for i, level in enumerate(sweep.levels):
        if on_level is not None:
            on_level(i, level)
        figures = None if out_dir is None else Path(out_dir) / level_dir(sweep, level)
        if figures is not None:
            figures.mkdir(parents=True, exist_ok=True)
        out.append(evaluate(level_options(options, sweep, level), seeds, out_dir=figures,
                            workers=workers, progress=progress, cluster=cluster))
    return out


def sweep_document(options: EvalOptions, sweep: Sweep, seeds: Sequence[int],
                   results: Sequence[Sequence[SeedResult]]) -> dict[str, Any]:
    """results.json of a sweep: the base options (the swept one null), each level's summary
    (mean, std, n) and every run with its level."""
    base = results_document(options, seeds, [])
    levels: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    for level, level_results in zip(sweep.levels, results, strict=True):
        doc = results_document(level_options(options, sweep, level), seeds, level_results)
        levels.append({'level': level, 'summary': doc['summary']})
        runs.extend({'level': level, **run} for run in doc['runs'])
    return {'scenario': base['scenario'], 'seeds': base['seeds'],
            'sweep': {sweep.name: list(sweep.levels)}, 'options': base['options'],
            'levels': levels, 'runs': runs}


def sweep_series(summaries: Sequence[Summary]) -> dict[str, dict[str, list[float | None]]]:
    """method -> metric -> the mean at each level (None where the metric is not defined)."""
    return {m: {k: [s[m][k]['mean'] for s in summaries] for k in METRICS}
            for m in (summaries[0] if summaries else ())}


def sweep_json(scenario: str, seeds: Sequence[int], sweep: Sweep,
               summaries: Sequence[Summary]) -> dict[str, Any]:
    """The `--json` line of a sweep: one mean per level for every method and metric."""
    return {'scenario': scenario, 'seeds': list(seeds),
            'sweep': {sweep.name: list(sweep.levels)}, 'methods': sweep_series(summaries)}

