"""What `csom eval` runs and scores: its scenarios, methods and metrics, the options of an
evaluation, one run's result and the seeds' syntax.

What each scenario, method and metric means is in docs/evaluation.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final

from csom_mapper.core.params import CsomParams
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.pipeline.settings import check_settings, settings_of

if TYPE_CHECKING:  # the noise model's type only; the sim is imported where a run needs it
    from sim_bridge.sensors import NoiseModel

__all__ = [
    'BAGS_SCENARIO',
    'BASELINES',
    'CLUTTERED_DECOYS',
    'CONTROLLERS',
    'CSOM_METHODS',
    'DATUMS',
    'EXPLORATION_BASELINES',
    'EXPLORATION_METRICS',
    'FIGURE_METHODS',
    'GPS_FAULTS',
    'GPS_MODELS',
    'IMU_FAULTS',
    'MAX_SEEDS',
    'METHODS',
    'METRICS',
    'ODOM_FAULTS',
    'RAW_CHANGES',
    'SCENARIOS',
    'SCENARIO_DECOYS',
    'SESSION_FIXED',
    'TIMING',
    'EvalOptions',
    'SeedResult',
    'parse_methods',
    'parse_seeds',
]

# scenario -> (nx, ny, victims) of a generated world; None = the paper world file.
SCENARIOS: Final[dict[str, tuple[int, int, int] | None]] = {
    'paper': None,
    'small': (6, 6, 3),
    'medium': (10, 10, 5),
    'large': (14, 14, 8),
    'decoys': (10, 10, 5),
    'cluttered': (10, 10, 5),
    'cluttered-large': (14, 14, 8),
}
#: scenario -> decoys its generated worlds hold (the others have none).
SCENARIO_DECOYS: Final[dict[str, int]] = {'decoys': 5}
#: scenario -> decoys of a cluttered world (sim_bridge.cluttered: persons against walls, in
#: corners, half behind rubble, in narrowed corridors, seen far and obliquely first).
CLUTTERED_DECOYS: Final[dict[str, int]] = {'cluttered': 5, 'cluttered-large': 8}
METHODS: Final = ('csom-projected', 'csom-no-negative', 'csom-robot', 'csom-raw', 'som', 'gng')
#: The methods whose maps a run's figure draws (csom_mapper/evaluation/figures.py).
FIGURE_METHODS: Final = ('som', 'csom-robot', 'csom-projected')
#: The methods that learn from csom-robot's victim samples (the paper's baselines).
BASELINES: Final = ('som', 'gng')
#: The CSOM methods: (name, victim position mode, pose source, parameter changes). csom-raw
#: is the GPS-only pipeline without the fused pose and the obstacle evidence (each fix as it
#: comes, the `max_step` jump filter, no chord test, no IR hits), with projected victims so
#: that what tells it from csom-projected is the pose and the linking.
#: csom-no-negative is csom-projected without negative evidence (victim_negative_support 0),
#: so that the gain of the victim states' negative evidence shows.
RAW_CHANGES: Final[dict[str, float]] = {'chord_tolerance': 0.0, 'obstacle_cell': 0.0}
CSOM_METHODS: Final[tuple[tuple[str, str, str, dict[str, float]], ...]] = (
    ('csom-projected', 'projected', 'fused', {}),
    ('csom-no-negative', 'projected', 'fused', {'victim_negative_support': 0.0}),
    ('csom-robot', 'robot', 'fused', {}),
    ('csom-raw', 'projected', 'gps', RAW_CHANGES),
)
METRICS: Final = ('victim_error_m', 'recall', 'false_victims', 'decoys_reported',
                  'missed_persons',
                  'time_to_inactive_s', 'time_to_all_victims_s', 'coverage',
                  'invalid_edges', 'edges_through_walls', 'nodes_in_obstacles', 'components',
                  'reachable', 'route_ratio', 'driven_route_ratio', 'us_per_obs', 'train_s')
TIMING: Final = ('us_per_obs', 'train_s')
GPS_MODELS: Final = ('uniform', 'gaussian')
# sim_bridge.gps_faults.GPS_FAULT_PRESETS's names (a test keeps the two the same).
GPS_FAULTS: Final = ('none', 'realistic')
# sim_bridge.odom_faults.ODOM_FAULT_PRESETS's and sim_bridge.imu_faults.IMU_FAULT_PRESETS's
# names (a test keeps them the same).
ODOM_FAULTS: Final = ('none', 'realistic')
IMU_FAULTS: Final = ('none', 'realistic')
# 'on': the sim's magnetometer heading on imu/heading (sim_bridge.magnetometer), fused gated.
MAGNETOMETERS: Final = ('none', 'on')
DATUMS: Final = ('known', 'first-fix')
#: Who drives a simulated run: the scripted tour past the goals ('path', which knows where the
#: victims are), the mapper's frontier goals ('frontier', csom_mapper.pipeline.exploring),
#: explore_lite's rule on an occupancy grid of the same IR driven by the same controller
#: ('grid-frontier', csom_mapper.core.grid_frontiers) or the IR-only wanderer ('explore',
#: until the duration).
CONTROLLERS: Final = ('path', 'frontier', 'grid-frontier', 'explore')
#: The exploration baselines of `--exploration-baselines` (with --controller frontier): method
#: -> the controller of its own run, whose csom-projected map it is scored by: explore_lite's
#: rule on an occupancy grid, the IR-only wanderer, and the scripted tour past the world's
#: goal points (an oracle: it knows where the victims are).
EXPLORATION_BASELINES: Final[dict[str, str]] = {
    'grid-frontier': 'grid-frontier', 'reactive': 'explore', 'scripted-oracle': 'path'}
#: The metrics of every method of a run that explores (a controller other than 'path'):
#: the true path's length and explored_fraction at the run's end
#: (csom_mapper/evaluation/explored.py), the time series of the latter in the run's info.
EXPLORATION_METRICS: Final = ('path_length_m', 'explored_fraction')
#: Session settings an evaluation decides itself: each method's pose source, the datum.
SESSION_FIXED: Final = ('pose_source', 'datum')
MAX_SEEDS: Final = 10_000
# EvalOptions.scenario of an evaluation of recorded runs (`evaluate_bags`), not a world.
BAGS_SCENARIO: Final = 'bags'


@dataclass(frozen=True, slots=True)
class EvalOptions:
    """What to run and how to score it; None noise or slip = the simulator's default.

    `odometry` adds the sim's wheel odometry to the messages: the fused pose (csom-projected,
    csom-no-negative, csom-robot) predicts with it, so without it those map from GPS and yaw
    alone and score far worse (edges through walls, nodes in obstacles); `gps_faults` is a
    preset of sim_bridge.gps_faults, `odom_faults` of sim_bridge.odom_faults (unequal wheel
    radii, slip bursts) and `imu_faults` of sim_bridge.imu_faults (a drifting gyro);
    `magnetometer` 'on' adds a 9-axis IMU's heading, disturbed near steel
    (sim_bridge.magnetometer), which the fused pose takes gated.
    """

    scenario: str = 'paper'
    duration: float = 1200.0         # s of sim time at most (the path usually ends first)
    gps_noise: float | None = None   # m: +-scale (uniform) or sigma (gaussian), both axes
    gps_model: NoiseModel = 'uniform'
    gps_faults: str = 'none'
    odom_faults: str = 'none'
    imu_faults: str = 'none'
    magnetometer: str = 'none'
    ir_noise: float | None = None    # m, uniform IR range noise amplitude
    odometry: bool = True
    odom_slip: float | None = None   # wheel slip, a fraction of each wheel's travel per step
    match_radius: float = 1.0        # m, victim matching
    coverage_radius: float = 0.5     # m, path coverage
    epochs: int = 100                # SOM and GNG passes over their samples
    datum: str = 'known'
    params: CsomParams = field(default_factory=CsomParams)
    # session settings (csom_mapper.pipeline.settings) for every CSOM method's session, by
    # name, checked; what is not given is the session's default (the mapper node's)
    session: Mapping[str, Any] = field(default_factory=dict)
    # the methods run and scored, in METHODS order (som and gng learn from csom-robot's
    # samples, so csom-robot is mapped, unscored, when only they need it)
    methods: tuple[str, ...] = METHODS
    controller: str = 'path'  # who drives a simulated run (CONTROLLERS)
    # with controller 'frontier': each of EXPLORATION_BASELINES from a run of its own too
    exploration_baselines: bool = False

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise EvalError(f'unknown controller {self.controller!r} (choose from '
                            f'{", ".join(CONTROLLERS)})')
        if self.exploration_baselines and self.controller != 'frontier':
            raise EvalError('the exploration baselines are measured beside --controller '
                            f'frontier, not {self.controller}')
        if self.scenario not in SCENARIOS and self.scenario != BAGS_SCENARIO:
            raise EvalError(f'unknown scenario {self.scenario!r} '
                            f'(choose from {", ".join(SCENARIOS)})')
        if self.gps_model not in GPS_MODELS:
            raise EvalError(f'unknown GPS model {self.gps_model!r} (choose from '
                            f'{", ".join(GPS_MODELS)})')
        if self.gps_faults not in GPS_FAULTS:
            raise EvalError(f'unknown GPS fault preset {self.gps_faults!r} (choose from '
                            f'{", ".join(GPS_FAULTS)})')
        for what, name, presets in (('odometry', self.odom_faults, ODOM_FAULTS),
                                    ('IMU', self.imu_faults, IMU_FAULTS),
                                    ('magnetometer', self.magnetometer, MAGNETOMETERS)):
            if name not in presets:
                raise EvalError(f'unknown {what} fault preset {name!r} (choose from '
                                f'{", ".join(presets)})')
        if self.datum not in DATUMS:
            raise EvalError(f'unknown datum {self.datum!r} (choose from {", ".join(DATUMS)})')
        for name in ('duration', 'match_radius', 'coverage_radius'):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise EvalError(f'{name} must be a positive number, got {value!r}')
        for name in ('gps_noise', 'ir_noise', 'odom_slip'):
            value = getattr(self, name)
            if value is not None and not (value >= 0 and math.isfinite(value)):
                unit = '' if name == 'odom_slip' else ' m'
                raise EvalError(f'{name} must be >= 0{unit}, got {value!r}')
        if self.epochs < 1:
            raise EvalError(f'epochs must be >= 1, got {self.epochs}')
        object.__setattr__(self, 'methods', parse_methods(self.methods))
        node_only = sorted(set(self.session) & {s.name for s in settings_of('node')})
        if node_only:
            raise EvalError(f'setting {node_only[0]} is a setting of the live node, not of a '
                            'mapping session')
        fixed = sorted(set(self.session) & set(SESSION_FIXED))
        if fixed:
            raise EvalError(f'setting {fixed[0]} is chosen by the evaluation itself (each '
                            'method has its pose source; --datum gives the datum)')
        try:
            object.__setattr__(self, 'session', dict(check_settings(self.session)))
        except ValueError as exc:
            raise EvalError(str(exc)) from None


    @property
    def exploring(self) -> bool:
        """Whether the runs explore (a controller other than the scripted tour): their
        methods carry EXPLORATION_METRICS."""
        return self.controller != 'path'

    @property
    def scored_methods(self) -> tuple[str, ...]:
        """The methods of a run's result: `methods`, then the exploration baselines."""
        return (*self.methods, *(EXPLORATION_BASELINES if self.exploration_baselines else ()))

    @property
    def scored_metrics(self) -> tuple[str, ...]:
        """The metrics of a run's methods: METRICS, and EXPLORATION_METRICS when exploring."""
        return (*METRICS, *(EXPLORATION_METRICS if self.exploring else ()))


@dataclass(frozen=True, slots=True)
class SeedResult:
    """One run's scores: method -> metric -> value (None = not applicable), and its facts."""

    seed: int
    methods: dict[str, dict[str, float | None]]
    info: dict[str, Any]


def parse_methods(methods: str | Sequence[str]) -> tuple[str, ...]:
    """'csom-projected,gng' or a sequence of names: known, distinct, in METHODS order; at
    least one."""
    names = ([m.strip() for m in methods.split(',')] if isinstance(methods, str)
             else [str(m) for m in methods])
    names = [m for m in names if m]
    if not names:
        raise EvalError(f'no methods given (choose from {", ".join(METHODS)})')
    unknown = [m for m in names if m not in METHODS]
    if unknown:
        raise EvalError(f'unknown method {unknown[0]!r} (choose from {", ".join(METHODS)})')
    return tuple(m for m in METHODS if m in names)


def parse_seeds(text: str) -> list[int]:
    """'0-9' (inclusive), '0,2,5', '3', or a mix ('0-2,7'): distinct seeds >= 0, in order."""
    seeds: list[int] = []
    seen: set[int] = set()
    for part in str(text).split(','):
        part = part.strip()
        try:
            if '-' in part:
                first, last = part.split('-', 1)
                lo, hi = int(first), int(last)
                if hi < lo:
                    raise EvalError(f'seed range {part!r} runs backwards (write {hi}-{lo})')
                if hi - lo >= MAX_SEEDS:
                    raise EvalError(f'too many seeds in {text!r} (at most {MAX_SEEDS})')
                chunk = list(range(lo, hi + 1))
            else:
                chunk = [int(part)]
        except ValueError as exc:
            if isinstance(exc, EvalError):
                raise
            raise EvalError(f"bad seeds {text!r}: use '0-9', '0,2,5' or '3' "
                            '(non-negative integers)') from None
        for seed in chunk:
            if seed not in seen:
                seen.add(seed)
                seeds.append(seed)
        if len(seeds) > MAX_SEEDS:
            raise EvalError(f'too many seeds in {text!r} (at most {MAX_SEEDS})')
    return seeds
