"""GPS errors beyond white noise: a wandering bias, outlier jumps and NO_FIX dropouts.

White noise alone flatters a mapper: real fixes are off by a bias that wanders over tens of
seconds (multipath, atmosphere), jump now and then by metres (a reflected signal locked on
for a moment), and drop out (under a slab, behind a wall). `GpsFaults` adds the three to the
white-noise fixes of `sensors.Gps`; every knob is a `GpsConfig` field, all off by default.

Decisions the models leave open:

- Bias: a first-order Gauss-Markov process per axis (east, north, up), stationary sigma
  `bias_sigma` (m), time constant `bias_tau` (s), sampled exactly at the fix period:
  b' = a b + sigma sqrt(1 - a^2) n with a = exp(-period / tau). It starts from its stationary
  distribution, so its variance is sigma^2 from the first fix on, and the NavSatFix
  covariance (white variance + sigma^2 per axis) is honest throughout.
- Outliers: start as a Poisson process of `outlier_rate` per second (probability
  1 - exp(-rate period) at each fix); a horizontal jump of exactly `outlier_magnitude` m in
  a uniformly random direction, held for `outlier_duration` s (0: one fix). Outliers are
  by nature not in the covariance.
- Dropouts: start as a Poisson process of `dropout_rate` per second and last
  `dropout_duration` s; the fixes in a dropout are sent with status NO_FIX (the position
  is still the faulty reading; consumers must ignore it, as msg_defs.parsers does).
- Durations are whole fixes: round(duration / period), at least one.
- Every fix draws the same six numbers from the fault stream whatever is switched on
  (three bias normals, outlier start, outlier direction, dropout start), so changing one
  knob never shifts the random draws of another; the white noise comes from its own stream
  and is untouched by any of this.

`GPS_FAULT_PRESETS` names whole sets of knobs ('none', 'realistic'); see `preset_values`.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple, Protocol

import numpy as np

from sim_bridge.errors import SimConfigError

FAULT_FIELDS: Final = ('bias_sigma', 'bias_tau', 'outlier_rate', 'outlier_magnitude',
                       'outlier_duration', 'dropout_rate', 'dropout_duration')
"""The GpsConfig fields a preset sets."""

GPS_FAULT_PRESETS: Final[dict[str, dict[str, float]]] = {
    # Everything off: the paper's white-noise GPS.
    'none': {'bias_sigma': 0.0, 'bias_tau': 30.0, 'outlier_rate': 0.0,
             'outlier_magnitude': 5.0, 'outlier_duration': 0.0, 'dropout_rate': 0.0,
             'dropout_duration': 3.0},
    # A consumer-grade receiver in a damaged building: a bias of 0.5 m (1 sigma per axis)
    # that wanders with a 30 s time constant, a 5 m multipath jump about every 50 s lasting
    # 1 s, and a 3 s loss of fix about every 100 s.
    'realistic': {'bias_sigma': 0.5, 'bias_tau': 30.0, 'outlier_rate': 0.02,
                  'outlier_magnitude': 5.0, 'outlier_duration': 1.0, 'dropout_rate': 0.01,
                  'dropout_duration': 3.0},
}
"""Named sets of the GPS fault knobs (`--gps-faults`, sim_node's `gps_faults`)."""


class FaultSettings(Protocol):
    """The fault knobs of FAULT_FIELDS, as `sensors.GpsConfig` holds them (read here by name,
    so that this module needs nothing of the sensors)."""

    @property
    def bias_sigma(self) -> float: ...
    @property
    def bias_tau(self) -> float: ...
    @property
    def outlier_rate(self) -> float: ...
    @property
    def outlier_magnitude(self) -> float: ...
    @property
    def outlier_duration(self) -> float: ...
    @property
    def dropout_rate(self) -> float: ...
    @property
    def dropout_duration(self) -> float: ...


def preset_values(name: str) -> dict[str, float]:
    """The GpsConfig fault fields of a preset (SimConfigError for an unknown name)."""
    values = GPS_FAULT_PRESETS.get(name)
    if values is None:
        raise SimConfigError(f'unknown GPS fault preset {name!r} '
                             f'(choose from {", ".join(GPS_FAULT_PRESETS)})')
    return dict(values)


def check_fault_fields(config: FaultSettings) -> None:
    """Refuse fault knobs outside their ranges (called by GpsConfig.__post_init__)."""
    for name in FAULT_FIELDS:
        value = getattr(config, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise SimConfigError(f'GPS {name} must be a finite number >= 0, got {value!r}')
    if config.bias_tau <= 0:
        raise SimConfigError(f'GPS bias_tau must be > 0 s, got {config.bias_tau!r}')


def faults_enabled(config: FaultSettings) -> bool:
    """Whether any fault is switched on (bias sigma, outlier or dropout rate > 0)."""
    return config.bias_sigma > 0 or config.outlier_rate > 0 or config.dropout_rate > 0


class FaultSample(NamedTuple):
    """What the faults do to one fix: an ENU offset (m) and whether the fix is valid."""

    offset: tuple[float, float, float]
    valid: bool


class GpsFaults:
    """The fault processes of one receiver, advanced once per fix (`period_s` apart)."""

    def __init__(self, config: FaultSettings, period_s: float,
                 rng: np.random.Generator) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise SimConfigError(f'GPS fault period must be > 0 s, got {period_s!r}')
        self.config = config
        self.rng = rng
        c = config
        self._decay = math.exp(-period_s / c.bias_tau)
        self._drive = c.bias_sigma * math.sqrt(1.0 - self._decay * self._decay)
        self._p_outlier = 1.0 - math.exp(-c.outlier_rate * period_s)
        self._p_dropout = 1.0 - math.exp(-c.dropout_rate * period_s)
        self._outlier_fixes = max(1, round(c.outlier_duration / period_s))
        self._dropout_fixes = max(1, round(c.dropout_duration / period_s))
        self.bias = c.bias_sigma * rng.normal(0.0, 1.0, 3)
        self._first = True
        self._outlier = (0.0, 0.0)
        self._outlier_left = 0
        self._dropout_left = 0

    @property
    def bias_variance(self) -> float:
        """The bias's stationary variance per axis (m^2), part of the fix covariance."""
        return self.config.bias_sigma ** 2

    def sample(self) -> FaultSample:
        """Advance every process by one fix and return its effect on that fix."""
        n = self.rng.normal(0.0, 1.0, 3)
        u_outlier, u_direction, u_dropout = self.rng.uniform(0.0, 1.0, 3)
        if self._first:
            self._first = False  # the initial bias is already this fix's stationary draw
        else:
            self.bias = self._decay * self.bias + self._drive * n
        if self._outlier_left == 0 and u_outlier < self._p_outlier:
            angle = 2.0 * math.pi * float(u_direction)
            m = self.config.outlier_magnitude
            self._outlier = (m * math.cos(angle), m * math.sin(angle))
            self._outlier_left = self._outlier_fixes
        if self._dropout_left == 0 and u_dropout < self._p_dropout:
            self._dropout_left = self._dropout_fixes
        ox, oy = self._outlier if self._outlier_left > 0 else (0.0, 0.0)
        valid = self._dropout_left == 0
        self._outlier_left = max(0, self._outlier_left - 1)
        self._dropout_left = max(0, self._dropout_left - 1)
        b = self.bias
        return FaultSample((float(b[0]) + ox, float(b[1]) + oy, float(b[2])), valid)
