"""A 2-D EKF over the robot's (x, y, yaw), the GPS bias and the gyro bias in the ENU `map`
frame: wheel odometry, GPS, the IMU's turn or yaw.

No ROS here: the caller turns messages into floats and feeds them in stamp order.
Frames follow REP 103/105 and robot_localization: `map` is ENU metres around the datum, wheel
odometry is in `odom`, and the estimate against the last odometry pose gives the `map -> odom`
transform (`map_from_odom`). The decisions:

- State and motion. The state is (x, y, yaw) in `map`, yaw wrapped to [-pi, pi). The input of a
  prediction is the increment between two consecutive odometry poses, expressed in the earlier
  odometry body frame, composed onto the state (x += R(yaw) (dx, dy), yaw += dyaw); covariance
  F P F^T + G Q G^T with G = R(yaw). The first odometry pose only sets the reference and, if no
  yaw has been measured yet, the yaw (the REP 105 prior: odom starts aligned with map).
- Increment noise Q. From the reported odometry covariances, when both are given: inverting
  the driver's own propagation, Q = G_o^T (P_k - F_o P_k-1 F_o^T) G_o. Used when positive
  semi-definite; drivers that publish a constant covariance give an indefinite difference and
  fall back to the default model, which is linear in distance and turn (variance per metre, per
  radian), so the same path gives the same covariance at 10 Hz or 100 Hz (Thrun's alphas on
  squared motions shrink with the rate): along-track a_tt*d + a_tr*|dyaw|, yaw a_rr*|dyaw| +
  a_rt*d, cross-track a_tr*|dyaw| + d^2*var_yaw/4 (heading error at mid-step). The default
  a_tt = 0.004 m^2/m is about 2 % slip (sigma 0.2 m after 10 m).
- The heading's motion (robot_localization's `imuN_differential`; msg_defs/assembler.py
  chooses by `imu_mode`). A real IMU's yaw is an integrated gyro's: its error is a slow
  drift, not white noise, so taken as an absolute measurement at 20 Hz it is believed far
  more than it deserves and the map bends with it. `predict_turn` takes instead the IMU's turn
  since its previous message (the change of its yaw, or its rate integrated) as the yaw's
  motion: yaw += turn (1 - k_g) - b_g dt, where b_g (rad/s) is a sixth state, the gyro's bias,
  a random walk (`gyro_bias_walk`) from a prior of `gyro_bias_sigma`, and k_g a seventh, its
  scale error (constant, prior `gyro_scale_error`), both set at the first turn input (a 0.8 %
  scale error turns the heading 0.013 rad a right angle, the same way at every left turn: as
  white noise per radian it would never be learnt). The turn's noise is the filter's model of
  a gyro, not the message's covariance (an integrated yaw's covariance is its whole error
  since the start, not the increment's): `gyro_arw`^2 dt. Nothing measures b_g and k_g
  directly: the fixes do, through the
  heading, as the wheels carry the position along it (the GPS course: a heading off by e
  moves the dead reckoning across the track by e times the distance, which the fixes see;
  the motion builds the position-yaw-bias-scale covariance that turns that into a heading and a
  bias correction). No separate course measurement: it would count the same fixes twice.
  While the IMU's turns carry the yaw (one within `odometry_timeout`) the wheels' turn and
  its noise are left out of the odometry prediction: unequal wheel radii turn the
  odometry's heading by about 0.025 rad a metre (0.4 % on a 0.16 m wheel base), far more
  than a calibrated MEMS gyro's bias (0.0005 rad/s) at 0.3 m/s. A turn after a longer gap
  only sets the reference (counted as `turn_gaps`: the wheels carried the yaw meanwhile).
  Through a GPS dropout the heading's variance grows by the gyro's noise and by the bias's
  uncertainty (b_g's variance times dt^2 per step, correlated: time squared) and the scale's
  (k_g's variance times the turn squared), so the fixes that come back are weighed against an
  honest heading. Without turn inputs the filter is the 5-state one bit for bit (the last two
  rows and columns stay zero, and the fix's update runs on the first five).
- GPS bias (a white-noise filter follows a wandering multipath bias, 0.4-0.6 m off). A fix reads
  position + bias + white noise. The bias (east, north) is two more states, a first-order
  Gauss-Markov process with time constant `gps_bias_tau` whose stationary covariance is
  `gps_bias_share` of the fix's reported covariance (receivers report their total error, and
  most of it is slow: multipath, atmosphere); the fix's white noise is the rest. The bias is
  aged at every input (b *= a, P_bb = a^2 P_bb + (1 - a^2) B, a = exp(-dt / tau)); its prior
  (mean 0, covariance B) is set at the first fix that models it. It is modelled only while
  odometry carries the position and the heading is known (yaw variance <= 0.01 rad^2):
  without odometry, or along an unknown heading, position and bias are one sum that no input
  tells apart, and the fix is then taken as white noise with its whole variance (so a
  GPS-only run is exactly the white-noise filter). A fix alone (the first one, a
  re-initialisation) sets p = fix - bias with the bias at its prior: P_pp = R_white + B,
  P_pb = -B. With share 0 the bias states stay 0 and the filter is the white-noise EKF
  robot_localization runs.
- The bias's share, estimated (`gps_share_window` > 0). Receivers report their total error,
  and how much of it is slow depends on the receiver and the site: a fixed share that is right
  at 0.3 m (a 0.5 m bias under 0.17 m of white noise: 0.9) is wrong at 2 m (0.06), and a share
  too low lets the filter follow a wandering bias into walls. Two consecutive accepted fixes
  (at most `_PAIR_GAP` apart, odometry carrying the position between them) differ by the
  robot's motion, which the odometry measures to millimetres over a fix period, by the bias's
  change (1 - a^2 of its variance, 1 % at 5 Hz and 30 s) and by two draws of the white noise.
  So the difference less the odometry's motion is the white noise's, twice its variance; the
  mean square over the last `gps_share_window` pairs (both axes; a mean, not a median, so that
  uniform and Gaussian noise alike give their variance, each square capped at the 1-dof gate
  of twice the reported variance) gives the white variance, and the share is 1 - white /
  reported, within [0, 0.99]. The prior `gps_bias_share` holds until 20 pairs are in. A fix
  joins its pair to the window only once it is accepted: a rejected fix (an outlier), a
  reset, or odometry that lost its reference makes no pair. With the window 0
  the share is `gps_bias_share` throughout, bit for bit; the default is 100 pairs (20 s at
  5 Hz; docs/decisions.md says why it is on).
- Gating. Squared Mahalanobis distance of the innovation against the chi-square quantile of
  `gate_probability` (2 dof for a fix, 1 dof for a yaw; 0.999 gives 13.82 and 10.83).
- Lock-out rule. A rejected fix starts (or extends) a run; it extends the run when its
  innovation agrees with the run's first one (their difference within the same gate, under the
  sum of both fix covariances plus the position variance the prediction added since). After
  `reinit_count` agreeing rejections in a row spanning `reinit_after` seconds (5 s: longer
  than a multipath jump) the position is re-initialised from the last fix
  (position covariance = that fix's, cross terms zero, yaw kept): a long dropout or a true
  divergence is a steady offset, an outlier is not. Yaw has the same rule with its own run. An
  accepted update ends the run. The price: GPS multipath that holds one offset for
  `reinit_count` fixes is believed.
- GPS-only. Odometry is missing when none arrived within `odometry_timeout` of an update. Then
  position is a random walk: the update first adds gps_only_process_noise * dt (m^2/s, dt since
  the state was last propagated) to each position variance, and gps_only_yaw_noise * dt to the
  yaw's (without odometry nothing else turns it, and a yaw that only shrinks would lock IMU yaw
  out on the first turn; not while the IMU's turns carry the yaw). The default 0.4 m^2/s suits
  0.3-1 m/s at 1-5 Hz: with 0.3 m fixes at 1 Hz the predicted innovation covariance settles
  near 0.6 m^2, so a 5 m jump is d^2 ~ 40 and a 0.3 m/s walk lags at d^2 ~ 0.2. When odometry
  comes back after updates carried the position, its first pose only resets the reference (its
  increment would count the same motion twice).
  Within the timeout after the last odometry the position is held: a stalled driver costs up
  to `odometry_timeout` of motion before the fixes take over.
- GPS-only with a gyro (`gps_only_speed_noise` > 0, the default; while the IMU's turns carry
  the yaw). A random walk jumps with every fix and lags behind a moving robot (0.2 m at
  0.3 m/s with 1 m fixes), and nothing in it measures the heading. A wheeled robot drives
  along its heading, so the speed along it becomes a state (robot_localization's state holds
  the body-frame velocity; here only the forward one, as its `two_d_mode` and a robot that
  cannot move sideways give): x += v cos(yaw) dt, y += v sin(yaw) dt at every input (the
  IMU's turns, 20 Hz, and the fixes), v a random walk of `gps_only_speed_noise`, the
  position a little noise of its own (`gps_only_side_noise`: slip, pushes). The fixes then
  measure the speed and, through the motion's position-yaw covariance, the heading (the GPS
  course). The speed joins as the last state when it first carries the position, from a
  prior of mean 0 and 1 (m/s)^2, and starts from that prior again whenever odometry or the
  random walk carried the step before. With 1 m Gaussian fixes at 5 Hz (test/
  test_pose_filter_speed.py) the position's error is about 0.6 of the random walk's. Without
  a gyro the heading is unknown and the random walk serves, as with the value 0.
- The absolute yaw (`update_yaw`, `imu_mode` 'absolute': a drift-free, magnetometer-
  referenced heading) is a measurement with the variance given, gated and locked out as
  below; in 'differential' the assembler takes the IMU's first yaw as one such measurement
  (the heading at the start, as navsat_transform_node takes the IMU's).
- Magnetometer (`update_heading`: a 9-axis IMU's absolute yaw, robot_localization's
  `imu1` with only its yaw fused, not differential). Steel near the sensor turns its heading
  by tens of degrees while its driver reports the same covariance (it cannot tell a
  disturbed field from a turn; sim_bridge/magnetometer.py), so it is gated like a fix: the
  squared Mahalanobis distance against the 1-dof quantile of `gate_probability`, each
  refusal counted (`heading_rejected`). The gate alone lets through every disturbance below
  about three standard deviations (7 degrees with a 2-degree compass and a well-known
  heading), and those come one after another along the same wall, each pulling the same way.
  So a heading must also come from a steady field: over the last `heading_window` s (5 s)
  the gyro carries the heading to a fraction of a degree, so in a clean field the
  magnetometer's innovations differ by its white noise only, while a field that steel bends
  changes as the robot drives past it and its innovations wander; their sample variance (at
  least 5 of them) must stay within `heading_spread`^2 (1.1^2) times the heading's variance
  (50 white samples at 10 Hz pass 85 % of the time).
  A disturbance that holds still over the window (standing still, driving along one long
  beam) passes this test and is left to the gate. Unlike the IMU's yaw a refused heading
  never starts a run, so no number of them re-initialises the yaw: a compass held by a steel
  beam for a minute agrees with itself the whole time. An accepted one pulls the heading, and
  through the heading's covariance with the gyro's bias and scale states it also corrects
  them.
- Walls (`update_wall_heading`, core/wall_heading.py). A wall along one of the building's axes
  measures the heading against the axis; gated like the magnetometer, never a run. Given axes (the
  building's plan) are exact: the wall is then an absolute yaw. Learnt axes are not: they are the
  walls' directions turned into `map` by the heading while they were seen, so they carry that
  heading's error, and walls held to them would hold every later heading to it (a learnt axis 1
  degree off bent a large world's map by a degree for 20 minutes). So a learnt axis becomes a
  state (the eighth, or the ninth after the speed), added as landmarks are in EKF SLAM
  (`learn_wall_axis`): its covariance row is the yaw's, its variance the yaw's plus the walls'
  scatter; a wall then measures yaw - axis (its innovation's variance at first only that scatter
  plus its own), and what corrects the heading later (the GPS course along a long leg) corrects
  the axis through their covariance. Until then the filter has seven states, bit for bit the same.
- Initialisation. `start_at` puts the robot at a known place (the entrance, when the datum is
  known: csom_mapper's map starts there); else the first fix sets the position and its
  covariance; before either, `initialised` is False and x, y are dead reckoning from (0, 0).
  The yaw starts at 0 with variance `initial_yaw_variance` (default pi^2/3: uniform on the
  circle) until odometry or a yaw update.
- Bad input raises PoseFilterError and leaves the filter unchanged: a NaN or infinite value, a
  stamp earlier than the previous input's (equal is allowed), a covariance of the wrong shape,
  asymmetric or not positive semi-definite (odometry) or not positive definite (fix, yaw). A
  fix that fails the gate is not bad input: it is a rejected `UpdateResult`.
- Speed. The state in Python floats and the 7x7 (up to 9x9) covariance as rows of Python floats,
  updated by row and column operations rather than matrix products (the prediction's F P F^T is
  one row and one column operation); only a fix's update (5 Hz) goes through numpy. Measured here
  (CPython 3.11, machine busy): ~10 us a prediction and ~6 us a yaw, where the same operations on
  a numpy 5x5 took ~43 and ~24 us, with bit-identical results (elementwise, in the same order).
  Input covariances are unpacked by hand (np.asarray on a 2x2 list costs more than the check).
  Deterministic: no randomness, no clock; the same inputs give bit-identical outputs.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np

from csom_mapper.core.checks import MAX_COORDINATE
from csom_mapper.core.errors import CsomError
from csom_mapper.core.param_spec import check_fields, param_field

__all__ = ['FilterCounters', 'Pose2D', 'PoseEstimate', 'PoseFilter', 'PoseFilterError',
           'PoseFilterParams', 'UpdateResult', 'chi2_quantile']

_TWO_PI: Final = 2.0 * math.pi
_MATRIX_TOLERANCE: Final = 1e-9  # relative to the largest diagonal entry
_HEADING_KNOWN: Final = 0.1 ** 2  # rad^2: the GPS bias is estimated only with a known heading
_PAIR_GAP: Final = 2.0  # s: two fixes further apart make no pair for the share's estimate
_PAIRS_NEEDED: Final = 20  # pairs before the estimated share replaces the prior
_MAX_SHARE: Final = 0.99  # gps_bias_share's own upper bound
_N: Final = 7  # states: x, y, yaw, GPS bias east, north, gyro bias, gyro scale error
_SPEED_PRIOR: Final = 1.0  # (m/s)^2: the speed state's prior (mean 0), up to a brisk walk


class PoseFilterError(CsomError, ValueError):
    """An input the filter must not take: NaN, a bad covariance, a stamp going backwards."""


@dataclass(frozen=True, slots=True)
class PoseFilterParams:
    """Every tunable of the pose filter; a bad value raises ValueError with its range."""

    gate_probability: float = param_field(
        0.999, 'an update whose squared Mahalanobis distance exceeds the chi-square quantile of '
        'this probability is rejected', low=0.5, high=0.999999)
    odom_alpha_trans_trans: float = param_field(
        0.004, 'default odometry model: along-track variance per metre travelled (m^2/m)',
        low=0.0, high=10.0)
    odom_alpha_trans_rot: float = param_field(
        0.0005, 'default odometry model: along- and cross-track variance per radian turned '
        '(m^2/rad)', low=0.0, high=10.0)
    odom_alpha_rot_rot: float = param_field(
        0.01, 'default odometry model: yaw variance per radian turned (rad^2/rad)',
        low=0.0, high=10.0)
    odom_alpha_rot_trans: float = param_field(
        0.0005, 'default odometry model: yaw variance per metre travelled (rad^2/m)',
        low=0.0, high=10.0)
    initial_yaw_variance: float = param_field(
        math.pi ** 2 / 3.0, 'yaw variance (rad^2) before any yaw is measured; pi^2/3 = unknown',
        low=0.0, high=100.0, low_open=True)
    gps_only_process_noise: float = param_field(
        0.4, 'without odometry, position variance added per second (m^2/s) before an update',
        low=0.0, high=1000.0, low_open=True)
    gps_only_yaw_noise: float = param_field(
        0.5, 'without odometry, yaw variance added per second (rad^2/s) before an update',
        low=0.0, high=1000.0, low_open=True)
    # a ground robot's speed changes by about 0.3 m/s within a second when it starts or
    # stops (0.3 m/s^2; a Pioneer 3-DX's default acceleration limit is 0.3 m/s^2)
    gps_only_speed_noise: float = param_field(
        0.05, 'without odometry, with the gyro carrying the heading: the speed along the '
        'heading becomes a state that wanders by this (m/s per sqrt(s)), so the fixes move a '
        'robot that can only drive forwards; 0: the position is a random walk '
        '(gps_only_process_noise)', low=0.0, high=100.0)
    gps_only_side_noise: float = param_field(
        0.01, 'with gps_only_speed_noise: position variance added per second (m^2/s) beyond '
        'the speed model (wheel slip, pushes sideways)', low=0.0, high=1000.0)
    odometry_timeout: float = param_field(
        1.0, 'odometry older than this (s) at an update counts as missing; set above the odometry '
        'period', low=0.0, high=3600.0, low_open=True)
    reinit_after: float = param_field(
        5.0, 'a run of agreeing rejected fixes re-initialises the position only once it spans '
        'this long (s): longer than a multipath jump, which must not be believed',
        low=0.0, high=3600.0)
    reinit_count: int = param_field(
        5, 'this many agreeing rejected updates in a row re-initialise the position (or yaw) from '
        'the last', low=2, high=1_000_000)
    gps_bias_share: float = param_field(
        0.5, "share of a fix's reported variance that is a slowly wandering bias (Gauss-Markov, "
        'gps_bias_tau), estimated as two more states; 0: white noise only', low=0.0, high=0.99)
    gps_bias_tau: float = param_field(
        30.0, 'time constant (s) of the GPS bias', low=0.0, high=1e6, low_open=True)
    gps_share_window: int = param_field(
        100, "estimate the bias's share from the last this many pairs of consecutive fixes (their "
        'difference against the odometry between them is white noise only); 0: the share is '
        'gps_bias_share throughout', low=0, high=100_000)
    # a consumer MEMS gyro (MPU-6050 class): noise density 0.005 deg/s/sqrt(Hz), 8.7e-5
    # rad/sqrt(s), taken five times over for a chassis shaken on rubble; a calibration at rest
    # leaves a bias of about 0.0005 rad/s, taken twice over
    gyro_arw: float = param_field(
        0.0005, "the gyro's angle random walk (rad/sqrt(s)): a turn input's heading variance is "
        'gyro_arw^2 per second', low=0.0, high=1.0)
    gyro_scale_error: float = param_field(
        0.01, "the gyro's scale error's prior (a fraction, 1 sigma), estimated as a state",
        low=0.0, high=1.0)
    gyro_bias_sigma: float = param_field(
        0.001, "the gyro bias's prior standard deviation (rad/s) at the first turn input",
        low=0.0, high=1.0)
    gyro_bias_walk: float = param_field(
        5e-5, 'how fast the gyro bias wanders (rad/s per sqrt(s))', low=0.0, high=1.0)
    heading_window: float = param_field(
        5.0, "a magnetometer heading is fused only when the innovations of the headings of the "
        'last this many seconds (at least 5) spread no more than heading_spread times their '
        'standard deviation', low=0.0, high=60.0, low_open=True)
    heading_spread: float = param_field(
        1.1, "the magnetometer headings' innovation spread allowed over heading_window, in "
        'their standard deviations', low=0.5, high=100.0)

    def __post_init__(self) -> None:
        """Each value checked by its spec."""
        check_fields(self)


class Pose2D(NamedTuple):
    """A planar pose: position (m) and yaw (rad, counter-clockwise from the x axis)."""

    x: float
    y: float
    yaw: float


Cov3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


class PoseEstimate(NamedTuple):
    """The filter's belief at `stamp` (s; None before any input), in `map`.

    `cov` is the 3x3 covariance of (x, y, yaw), rows of floats. Until `initialised` (the first
    fix) x and y are dead reckoning from (0, 0), not a map position.
    """

    stamp: float | None
    x: float
    y: float
    yaw: float
    cov: Cov3
    initialised: bool


class UpdateResult(NamedTuple):
    """What one fix or yaw did: accepted or gated out, its squared Mahalanobis distance.

    `reset` is True when the value was taken as is instead of fused (the first fix, or the
    re-initialisation after a run of agreeing rejections); then `accepted` is True too.
    """

    accepted: bool
    mahalanobis_sq: float
    reset: bool


class FilterCounters(NamedTuple):
    """Inputs processed per source, for diagnostics; each update counts in exactly one field."""

    odometry: int
    gps_accepted: int
    gps_rejected: int
    gps_resets: int
    yaw_accepted: int
    yaw_rejected: int
    yaw_resets: int
    turns: int = 0
    turn_gaps: int = 0
    heading_accepted: int = 0
    heading_rejected: int = 0
    wall_accepted: int = 0
    wall_rejected: int = 0
    wall_offset_accepted: int = 0
    wall_offset_rejected: int = 0


class _Run(NamedTuple):
    """Consecutive rejected updates that agree: how many, and the first one's numbers."""

    length: int
    innovation: tuple[float, float]
    covariance: tuple[float, float, float]  # the measurement's (xx, xy, yy), or (var, 0, 0)
    prior: tuple[float, float]  # the filter's variances then: (pxx, pyy), or (ptt, 0)
    since: float = 0.0  # the first one's stamp (s)


class _OdometryPose(NamedTuple):
    """The last odometry pose in `odom`, and its covariance if the driver gave one."""

    stamp: float
    x: float
    y: float
    yaw: float
    covariance: tuple[float, ...] | None  # (xx, xy, xt, yy, yt, tt)


def chi2_quantile(probability: float, dof: int) -> float:
    """The chi-square quantile for 1 or 2 degrees of freedom (closed form / erf inverted)."""
    if dof == 2:
        return -2.0 * math.log1p(-probability)
    if dof != 1:
        raise ValueError(f'dof must be 1 or 2, got {dof!r}')
    z = 1.0  # Newton on erf(z) = p; converges from 1 for p in [0.5, 1)
    for _ in range(100):
        step = (math.erf(z) - probability) / (2.0 / math.sqrt(math.pi) * math.exp(-z * z))
        z -= step
        if abs(step) < 1e-15 * z:
            break
    return 2.0 * z * z


def _wrap(angle: float) -> float:
    """The angle in [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


class PoseFilter:
    """The EKF; feed it in stamp order, read `state()`. See the module docstring for the model."""

    def __init__(self, params: PoseFilterParams | None = None) -> None:
        self.params = params if params is not None else PoseFilterParams()
        p = self.params
        self._fix_gate = chi2_quantile(p.gate_probability, 2)
        self._yaw_gate = chi2_quantile(p.gate_probability, 1)
        self._bias_share = p.gps_bias_share
        # the share's estimate: the last accepted fix, the dead reckoning then and the cap of
        # its squares (None when the next fix makes no pair), and the window's white squares
        self._pair_from: tuple[float, float, float, float, float, float] | None = None
        self._white_sq: deque[float] = deque(maxlen=2 * p.gps_share_window)
        self._share_taken = 0.0  # the bias's share of the last fix's variance
        # the robot's dead reckoning alone (the filter's motion, never its updates): a frame
        # that drifts over minutes but holds over seconds, for shapes seen along the way
        self._local_x = self._local_y = self._local_yaw = 0.0
        # the state (x, y, yaw, bias east, bias north), and its 5x5 covariance
        self._x = self._y = self._yaw = 0.0
        self._bias_east = self._bias_north = 0.0
        # rows of Python floats: scalar work on them is several times faster than numpy's on
        # a 5x5 array; only the fix's update goes through numpy (module docstring, Speed)
        self._covariance = [[0.0] * _N for _ in range(_N)]
        self._covariance[2][2] = p.initial_yaw_variance
        self._gyro_bias = 0.0  # rad/s, the sixth state: it joins at the first turn input
        self._gyro_scale = 0.0  # the gyro's scale error (a fraction), the seventh: with it
        self._gyro_known = False
        # states that join later, at the end in the order they join (their index, or None):
        # the building's axis (`learn_wall_axis`) and the speed without odometry (`_coast`)
        self._axis = 0.0  # rad
        self._axis_at: int | None = None
        self._speed = 0.0  # m/s along the heading
        self._speed_at: int | None = None
        self._coasting = False  # the speed model carried the last step
        self._turn_stamp: float | None = None  # the last turn input's stamp
        self._bias_covariance = ((0.0, 0.0), (0.0, 0.0))  # the bias's stationary covariance
        self._bias_known = False  # its prior is set at the first fix (from that fix's covariance)
        self._bias_aged_to: float | None = None  # the bias is aged up to here
        self._stamp: float | None = None
        self._noise_added_to: float | None = None  # the process noise is accounted up to here
        self._odometry: _OdometryPose | None = None
        self._walked = False  # updates carried the position while odometry was missing
        self._initialised = False
        self._yaw_measured = False
        self._gps_run: _Run | None = None
        self._yaw_run: _Run | None = None
        # the magnetometer's recent (stamp, innovation), for its steady-field test
        self._heading_innovations: deque[tuple[float, float]] = deque()
        self._counts = dict.fromkeys(FilterCounters._fields, 0)  # by FilterCounters' names

    # -- inputs ---------------------------------------------------------------------------

    def start_at(self, stamp: float, x: float, y: float, variance: float) -> None:
        """The robot is known to be at (x, y) (m, in `map`) within `variance` (m^2 per axis)."""
        stamp = self._checked_stamp(stamp)
        x, y = _position('start', x, y)
        (variance,) = _finite('start', variance)
        if not variance > 0.0:
            raise PoseFilterError(f'start variance must be positive, got {variance!r}')
        self._stamp = stamp
        self._age_bias(stamp)
        self._x, self._y = x, y
        pm = self._covariance
        pm[0][:] = [0.0] * len(pm)
        pm[1][:] = [0.0] * len(pm)
        for row in pm:
            row[0] = row[1] = 0.0
        pm[0][0] = pm[1][1] = variance
        self._after_reset(stamp)

    def predict_odometry(self, stamp: float, x: float, y: float, yaw: float,
                         cov: Sequence[Sequence[float]] | np.ndarray | None = None) -> None:
        """A wheel-odometry pose in `odom` (its x, y, yaw covariance, if the driver gives one)."""
        stamp = self._checked_stamp(stamp)
        x, y = _position('odometry pose', x, y)
        (yaw,) = _finite('odometry pose', yaw)
        c6 = None if cov is None else _semidefinite_3x3(cov, 'odometry covariance')
        ref = self._odometry
        self._stamp = stamp
        self._odometry = _OdometryPose(stamp, x, y, yaw, c6)
        self._counts['odometry'] += 1
        self._coasting = False
        self._age_bias(stamp)
        if ref is None or self._walked:
            self._pair_from = None  # the motion since the last fix is not all in the state
            if ref is None and not self._yaw_measured:
                self._yaw = _wrap(yaw)
            self._walked = False
            self._noise_added_to = stamp
            return
        ex, ey = x - ref.x, y - ref.y
        c, s = math.cos(ref.yaw), math.sin(ref.yaw)
        dx, dy, dyaw = c * ex + s * ey, c * ey - s * ex, _wrap(yaw - ref.yaw)
        q = None
        if c6 is not None and ref.covariance is not None:
            grown = _propagated(ref.covariance, ex, ey)
            q = _rotated(tuple(a - b for a, b in zip(c6, grown, strict=True)), c, -s)
            if not _is_semidefinite(q):
                q = None
        if q is None:
            q = self._default_increment_cov(dx, dy, dyaw)
        if self._gyro_carries(stamp):
            # the IMU's turns carry the yaw: the wheels' turn and its noise are left out
            dyaw = 0.0
            q = (q[0], q[1], 0.0, q[3], 0.0, 0.0)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        mx, my = c * dx - s * dy, s * dx + c * dy
        # P = F P F^T, F the identity but for d(x, y)/d(yaw) = (-my, mx): a row and a column op
        pm = self._covariance
        r0, r1, r2 = pm[0], pm[1], pm[2]
        for j in range(len(pm)):
            r0[j] -= my * r2[j]
            r1[j] += mx * r2[j]
        for row in pm:
            row[0] -= my * row[2]
            row[1] += mx * row[2]
        qxx, qxy, qxt, qyy, qyt, qtt = _rotated(q, c, s)
        r0[0] += qxx
        r0[1] += qxy
        r0[2] += qxt
        r1[0] += qxy
        r1[1] += qyy
        r1[2] += qyt
        r2[0] += qxt
        r2[1] += qyt
        r2[2] += qtt
        self._x += mx
        self._y += my
        self._yaw = _wrap(self._yaw + dyaw)
        lc, ls = math.cos(self._local_yaw), math.sin(self._local_yaw)
        self._local_x += lc * dx - ls * dy
        self._local_y += ls * dx + lc * dy
        self._local_yaw = _wrap(self._local_yaw + dyaw)
        self._noise_added_to = stamp

    def predict_turn(self, stamp: float, turn: float) -> bool:
        """The IMU's turn (rad) since its previous turn input (its yaw's change, or its rate
        integrated): yaw += turn (1 - scale error) - gyro bias dt. False when it only set the
        reference (the first, or after a gap longer than `odometry_timeout`, when the wheels
        carried the yaw)."""
        stamp = self._checked_stamp(stamp)
        (turn,) = _finite('turn', turn)
        p = self.params
        if p.gps_only_speed_noise > 0.0:  # the speed model carries the position to here
            self._propagate_without_odometry(stamp)
        self._stamp = stamp
        self._age_bias(stamp)
        previous, self._turn_stamp = self._turn_stamp, stamp
        self._counts['turns'] += 1
        pm = self._covariance
        if not self._gyro_known:
            self._gyro_known = True
            pm[5][5] = p.gyro_bias_sigma * p.gyro_bias_sigma
            pm[6][6] = p.gyro_scale_error * p.gyro_scale_error
        if previous is None or stamp - previous > p.odometry_timeout:
            self._counts['turn_gaps'] += previous is not None
            return False
        dt = stamp - previous
        # P = F P F^T, F the identity but for d(yaw)/d(gyro bias) = -dt and d(yaw)/d(scale
        # error) = -turn: a row and a column op
        r2, r5, r6 = pm[2], pm[5], pm[6]
        for j in range(len(pm)):
            r2[j] -= dt * r5[j] + turn * r6[j]
        for row in pm:
            row[2] -= dt * row[5] + turn * row[6]
        r2[2] += p.gyro_arw * p.gyro_arw * dt
        r5[5] += p.gyro_bias_walk * p.gyro_bias_walk * dt
        step = turn * (1.0 - self._gyro_scale) - self._gyro_bias * dt
        self._yaw = _wrap(self._yaw + step)
        self._local_yaw = _wrap(self._local_yaw + step)
        return True

    def update_gps(self, stamp: float, east: float, north: float,
                   cov: Sequence[Sequence[float]] | np.ndarray) -> UpdateResult:
        """A fix in local ENU metres with its 2x2 covariance (NavSatFix position_covariance)."""
        stamp = self._checked_stamp(stamp)
        east, north = _position('fix', east, north)
        r = _definite_2x2(cov, 'fix covariance')
        self._stamp = stamp
        # without odometry, or while the heading is unknown, position and bias cannot be told
        # apart (odometry pins only the position's increments, and only along a known
        # heading): the fix is then taken as white noise, its whole variance
        carried = self._propagate_without_odometry(stamp)
        estimating = self.params.gps_share_window > 0
        # this fix's pair with the last joins the share's window only once the fix is accepted
        pair = self._pair_with(stamp, east, north, carried) if estimating else None
        known = carried and self._covariance[2][2] <= _HEADING_KNOWN
        share = (self._estimated_share(r, pair) if estimating else self._bias_share) if known \
            else 0.0
        self._share_taken = share
        self._age_bias(stamp)
        rw = (r[0] * (1.0 - share), r[1] * (1.0 - share), r[2] * (1.0 - share))
        # an estimated share of 0 still sets the bias's covariance (to 0): the bias then decays
        if share > 0.0 or (estimating and known and self._bias_known):
            self._bias_covariance = ((r[0] * share, r[1] * share), (r[1] * share, r[2] * share))
            if not self._bias_known:
                self._bias_known = True
                for row in (*self._covariance[:3], *self._covariance[5:]):
                    row[3:5] = (0.0, 0.0)
                tail = [0.0] * (len(self._covariance) - 5)
                self._covariance[3] = [0.0, 0.0, 0.0, *self._bias_covariance[0], *tail]
                self._covariance[4] = [0.0, 0.0, 0.0, *self._bias_covariance[1], *tail]
        if not self._initialised:
            self._reset_to_fix(stamp, east, north, rw)
            self._counts['gps_resets'] += 1
            return UpdateResult(True, 0.0, True)
        # until the gyro bias joins (the first turn input) its row and column are zero: the
        # update runs on the first five states, the same products as a 5-state filter's (the
        # axis, once learnt, joins with the gyro's two, zero or not)
        size = len(self._covariance)
        n = size if self._gyro_known or size > _N else 5
        pm = np.array(self._covariance if n == size else [row[:5] for row in self._covariance[:5]])
        # the fix sees position + bias: H = [I2, 0, I2, 0]
        pht = pm[:, 0:2] + pm[:, 3:5]
        hph = pht[0:2] + pht[3:5]
        nx, ny = east - (self._x + self._bias_east), north - (self._y + self._bias_north)
        hxx, hxy, hyy = float(hph[0, 0]), float(hph[0, 1]), float(hph[1, 1])
        s11, s12, s22 = hxx + rw[0], hxy + rw[1], hyy + rw[2]
        d2 = _mahalanobis_squared(nx, ny, s11, s12, s22)
        if d2 > self._fix_gate:
            run = self._gps_run
            if run is None or not _agrees(run, (nx, ny), r, (hxx, hyy), self._fix_gate, False):
                run = _Run(0, (nx, ny), r, (hxx, hyy), stamp)
            run = run._replace(length=run.length + 1)
            if (run.length >= self.params.reinit_count
                    and stamp - run.since >= self.params.reinit_after):
                self._reset_to_fix(stamp, east, north, rw)
                self._counts['gps_resets'] += 1
                return UpdateResult(True, d2, True)
            self._gps_run = run
            self._pair_from = None  # a rejected fix makes no pair with the next
            self._counts['gps_rejected'] += 1
            return UpdateResult(False, d2, False)
        det = s11 * s22 - s12 * s12
        gain = pht @ np.array(((s22, -s12), (-s12, s11))) / det  # K = P H^T S^-1, 5x2
        dx, dy, dyaw, dbx, dby, *dbg = (gain @ (nx, ny)).tolist()
        self._x += dx
        self._y += dy
        self._yaw = _wrap(self._yaw + dyaw)
        self._bias_east += dbx
        self._bias_north += dby
        if dbg:
            self._gyro_bias += dbg[0]
            self._gyro_scale += dbg[1]
            self._step_late_states(dbg[2:])
        pm -= gain @ pht.T
        pm += pm.T
        pm *= 0.5
        rows = pm.tolist()
        self._covariance = rows if n == size else (
            [[*row, 0.0, 0.0] for row in rows] + [[0.0] * _N, [0.0] * _N])
        self._gps_run = None
        if pair is not None:
            self._white_sq.extend(pair)
        if estimating and carried:
            # a white difference is two draws of at most the reported variance: one beyond
            # the 1-dof gate of that is no white noise (an outlier the fix gate let through)
            cap = self._yaw_gate * (r[0] + r[2])
            self._pair_from = (stamp, east, north, self._local_x, self._local_y, cap)
        self._counts['gps_accepted'] += 1
        return UpdateResult(True, d2, False)

    def update_yaw(self, stamp: float, yaw: float, variance: float) -> UpdateResult:
        """An absolute yaw in `map` (rad, e.g. an ENU IMU orientation) with its variance."""
        return self._update_yaw(stamp, yaw, variance, heading=False)

    def update_wall_heading(self, stamp: float, yaw: float, variance: float,
                            axis: float | None = None) -> UpdateResult:
        """A heading from a wall along one of the building's axes (core/wall_heading.py):
        gated as a yaw, but never a run (a wall off the axes must not re-initialise the yaw).
        Once the axis is a state (`learn_wall_axis`) the wall measures the heading against
        it (H = yaw - axis), and `axis` is the one the wall's `yaw` was taken against (rad,
        it is moved to the state's)."""
        if self._axis_at is not None and axis is not None:
            (axis,) = _finite('wall axis', axis)
            quarter = 0.5 * math.pi  # the axes repeat every right angle
            yaw += (self._axis - axis + 0.5 * quarter) % quarter - 0.5 * quarter
        return self._update_yaw(stamp, yaw, variance, heading=True, counter='wall')

    def update_wall_offset(self, stamp: float, normal: float, innovation: float,
                           variance: float) -> UpdateResult:
        """A wall seen again (core/wall_map.py): the position's error along the unit normal
        (cos normal, sin normal) is `innovation` (m) with `variance` (m^2); H = n^T on the
        position. Gated (1 dof); a refused one is counted and never starts a run."""
        stamp = self._checked_stamp(stamp)
        normal, innovation, variance = _finite('wall offset', normal, innovation, variance)
        if not variance > 0.0:
            raise PoseFilterError(f'wall offset variance must be positive, got {variance!r}')
        self._stamp = stamp
        self._propagate_without_odometry(stamp)
        self._age_bias(stamp)
        pm = self._covariance
        nx, ny = math.cos(normal), math.sin(normal)
        col = [row[0] * nx + row[1] * ny for row in pm]
        s = col[0] * nx + col[1] * ny + variance
        d2 = innovation * innovation / s
        if d2 > self._yaw_gate:
            self._counts['wall_offset_rejected'] += 1
            return UpdateResult(False, d2, False)
        self._scalar_update(col, s, innovation)
        self._counts['wall_offset_accepted'] += 1
        return UpdateResult(True, d2, False)

    def learn_wall_axis(self, axis: float, variance: float) -> None:
        """The building's axis (rad, in `map`), learnt from walls turned into `map` by the
        heading now, becomes a state (the last): its error is the heading's (its covariance
        row is the yaw's) plus `variance` (rad^2, the walls' own scatter). Later walls then
        measure the heading against it, and the fixes that correct the heading correct it
        too (module docstring, Walls). Once only; a second call is ignored."""
        (axis, variance) = _finite('wall axis', axis, variance)
        if not variance >= 0.0:
            raise PoseFilterError(f'wall axis variance must not be negative, got {variance!r}')
        if self._axis_at is not None:
            return
        pm = self._covariance
        n = len(pm)
        for row in pm:
            row.append(row[2])
        pm.append([*pm[2][:n], pm[2][2] + variance])
        self._axis = axis
        self._axis_at = n

    def wall_axis(self) -> tuple[float, float] | None:
        """The building's axis as the filter holds it (rad, in [0, pi/2)) and its variance;
        None until `learn_wall_axis`."""
        a = self._axis_at
        if a is None:
            return None
        return (self._axis % (0.5 * math.pi), self._covariance[a][a])

    def update_heading(self, stamp: float, yaw: float, variance: float) -> UpdateResult:
        """A magnetometer's absolute heading in `map` (rad) with its variance: gated as a yaw,
        but a refused one never starts a run (module docstring, Magnetometer)."""
        return self._update_yaw(stamp, yaw, variance, heading=True)

    def _update_yaw(self, stamp: float, yaw: float, variance: float, *,
                    heading: bool, counter: str = 'heading') -> UpdateResult:
        """The absolute yaw's update; `heading`: the magnetometer's or a wall's (no lock-out
        rule; the magnetometer's `counter` also asks for a steady field)."""
        stamp = self._checked_stamp(stamp)
        yaw, variance = _finite('yaw', yaw, variance)
        if not variance > 0.0:
            raise PoseFilterError(f'yaw variance must be positive, got {variance!r}')
        self._stamp = stamp
        self._propagate_without_odometry(stamp)
        self._age_bias(stamp)
        pm = self._covariance
        # a wall against the axis state measures yaw - axis: H = e_yaw - e_axis
        a = self._axis_at
        against = counter == 'wall' and a is not None
        ptt = pm[2][2] - 2.0 * pm[2][a] + pm[a][a] if a is not None and against else pm[2][2]
        nu = _wrap(yaw - self._yaw)
        s = ptt + variance
        d2 = nu * nu / s
        if heading and ((counter == 'heading' and not self._steady_field(stamp, nu, variance))
                        or d2 > self._yaw_gate):
            self._counts[f'{counter}_rejected'] += 1
            return UpdateResult(False, d2, False)
        if d2 > self._yaw_gate:
            run = self._yaw_run
            r = (variance, 0.0, 0.0)
            if run is None or not _agrees(run, (nu, 0.0), r, (ptt, 0.0), self._yaw_gate, True):
                run = _Run(0, (nu, 0.0), r, (ptt, 0.0))
            run = run._replace(length=run.length + 1)
            if run.length < self.params.reinit_count:
                self._yaw_run = run
                self._counts['yaw_rejected'] += 1
                return UpdateResult(False, d2, False)
            self._yaw = _wrap(yaw)
            pm[2][:] = [0.0] * len(pm)
            for row in pm:
                row[2] = 0.0
            pm[2][2] = variance
            self._yaw_run = None
            self._yaw_measured = True
            self._counts['yaw_resets'] += 1
            return UpdateResult(True, d2, True)
        col = [row[2] - row[a] for row in pm] if a is not None and against else \
            [row[2] for row in pm]
        self._scalar_update(col, s, nu)
        self._yaw_measured = True
        if heading:
            self._counts[f'{counter}_accepted'] += 1
            return UpdateResult(True, d2, False)
        self._yaw_run = None
        self._counts['yaw_accepted'] += 1
        return UpdateResult(True, d2, False)

    def _scalar_update(self, col: list[float], s: float, nu: float) -> None:
        """A scalar measurement's Kalman step: `col` = P H^T, `s` its innovation variance,
        `nu` the innovation; the state moves by K nu (K = col / s), P -= K col^T."""
        gain = [c / s for c in col]
        dx, dy, dyaw, dbx, dby, dbg, dks, *late = (g * nu for g in gain)
        self._step_late_states(late)
        self._x += dx
        self._y += dy
        self._yaw = _wrap(self._yaw + dyaw)
        self._bias_east += dbx
        self._bias_north += dby
        self._gyro_bias += dbg
        self._gyro_scale += dks
        pm = self._covariance
        for g, row in zip(gain, pm, strict=True):
            for j in range(len(pm)):
                row[j] -= g * col[j]

    # -- outputs --------------------------------------------------------------------------

    def state(self) -> PoseEstimate:
        """The current estimate, an immutable snapshot."""
        c = self._covariance
        cov = ((c[0][0], c[0][1], c[0][2]), (c[1][0], c[1][1], c[1][2]),
               (c[2][0], c[2][1], c[2][2]))
        return PoseEstimate(self._stamp, self._x, self._y, self._yaw, cov, self._initialised)

    def gyro_bias(self) -> tuple[float, float]:
        """The estimated gyro bias (rad/s) and its variance; (0, 0) before a turn input."""
        return (self._gyro_bias, self._covariance[5][5])

    def gyro_scale_error(self) -> tuple[float, float]:
        """The estimated gyro scale error (a fraction: it reads (1 + e) times the true turn)
        and its variance; (0, 0) before a turn input."""
        return (self._gyro_scale, self._covariance[6][6])

    def speed(self) -> tuple[float, float] | None:
        """The speed along the heading (m/s) and its variance, estimated without odometry
        (`gps_only_speed_noise`); None until the speed model first carried the position."""
        k = self._speed_at
        return None if k is None else (self._speed, self._covariance[k][k])

    def gps_bias(self) -> tuple[float, float]:
        """The estimated GPS bias (east, north, m): a fix reads position + bias + noise."""
        return (self._bias_east, self._bias_north)

    def local_pose(self) -> Pose2D | None:
        """The dead reckoning alone (the filter's own motion from odometry and gyro, never an
        update's correction), from (0, 0, 0): it drifts over minutes but not over the seconds a
        wall takes to pass; the map's yaw less its yaw turns it into `map`. None while no
        odometry carries the position (within `odometry_timeout`): nothing moves it then."""
        odom = self._odometry
        if odom is None or self._stamp is None or (
                self._stamp - odom.stamp > self.params.odometry_timeout):
            return None
        return Pose2D(self._local_x, self._local_y, self._local_yaw)

    def gps_share(self) -> float:
        """The bias's share of the last fix's reported variance (0 when that fix was taken as
        white noise: no odometry, or an unknown heading; estimated with gps_share_window)."""
        return self._share_taken

    def position_sigma(self) -> float:
        """The square root of the largest eigenvalue of the position covariance (m)."""
        pxx, pxy, pyy = self._covariance[0][0], self._covariance[0][1], self._covariance[1][1]
        half_sum = 0.5 * (pxx + pyy)
        half_diff = 0.5 * (pxx - pyy)
        return math.sqrt(max(half_sum + math.hypot(half_diff, pxy), 0.0))

    def counters(self) -> FilterCounters:
        """How many inputs of each source were processed, accepted, rejected or reset."""
        return FilterCounters(**self._counts)

    def map_from_odom(self) -> Pose2D | None:
        """The pose of `odom` in `map` (the TF map -> odom); None before a fix and an odometry."""
        if self._odometry is None or not self._initialised:
            return None
        o = self._odometry
        yaw = _wrap(self._yaw - o.yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        return Pose2D(self._x - (c * o.x - s * o.y), self._y - (s * o.x + c * o.y), yaw)

    # -- internals ------------------------------------------------------------------------

    def _checked_stamp(self, stamp: float) -> float:
        """The stamp as a float, or PoseFilterError when it is not finite or goes back."""
        (stamp,) = _finite('stamp', stamp)
        if self._stamp is not None and stamp < self._stamp:
            raise PoseFilterError(
                f'time went backwards: stamp {stamp!r} s after {self._stamp!r} s')
        return stamp

    def _default_increment_cov(self, dx: float, dy: float, dyaw: float) -> tuple[float, ...]:
        """The default increment covariance in the earlier body frame (module docstring)."""
        p = self.params
        d2 = dx * dx + dy * dy
        d, turn = math.sqrt(d2), abs(dyaw)
        v_yaw = p.odom_alpha_rot_rot * turn + p.odom_alpha_rot_trans * d
        v_side = p.odom_alpha_trans_rot * turn
        v_along = p.odom_alpha_trans_trans * d + v_side
        v_cross = v_side + 0.25 * d2 * v_yaw
        if d2 == 0.0:
            return (v_along, 0.0, 0.0, v_cross, 0.0, v_yaw)
        ux, uy = dx / d, dy / d  # along-track unit vector in the body frame
        return (v_along * ux * ux + v_cross * uy * uy, (v_along - v_cross) * ux * uy, 0.0,
                v_along * uy * uy + v_cross * ux * ux, 0.0, v_yaw)

    def _steady_field(self, stamp: float, nu: float, variance: float) -> bool:
        """Whether the magnetometer's innovations over `heading_window` (this one included,
        at least 5) spread within `heading_spread` standard deviations (module docstring)."""
        p = self.params
        window = self._heading_innovations
        window.append((stamp, nu))
        while window and window[0][0] < stamp - p.heading_window:
            window.popleft()
        if len(window) < 5:
            return False
        ref = window[0][1]
        values = [_wrap(v - ref) for _, v in window]
        mean = sum(values) / len(values)
        spread = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
        return spread <= p.heading_spread ** 2 * variance

    def _gyro_carries(self, stamp: float) -> bool:
        """Whether the IMU's turns carry the yaw: one came within `odometry_timeout`."""
        turned = self._turn_stamp
        return turned is not None and stamp - turned <= self.params.odometry_timeout

    def _age_bias(self, stamp: float) -> None:
        """The bias's Gauss-Markov step to `stamp`: b *= a, P_bb = a^2 P_bb + (1 - a^2) B."""
        if self._bias_aged_to is None or not self._bias_known:
            self._bias_aged_to = stamp
            return
        dt = stamp - self._bias_aged_to
        if dt <= 0.0:
            return
        self._bias_aged_to = stamp
        a = math.exp(-dt / self.params.gps_bias_tau)
        self._bias_east *= a
        self._bias_north *= a
        pm = self._covariance
        for row in pm[3:5]:
            for j in range(len(pm)):
                row[j] *= a
        for row in pm:
            row[3] *= a
            row[4] *= a
        grow = 1.0 - a * a
        (b00, b01), (b10, b11) = self._bias_covariance
        pm[3][3] += grow * b00
        pm[3][4] += grow * b01
        pm[4][3] += grow * b10
        pm[4][4] += grow * b11

    def _pair_with(self, stamp: float, east: float, north: float,
                   carried: bool) -> tuple[float, float] | None:
        """The white noise of this fix and the last: their difference less the odometry's
        motion between them, squared per axis (each capped), for the share's window; None
        when they make no pair."""
        last, self._pair_from = self._pair_from, None
        if last is None or not carried:
            return None
        t0, e0, n0, lx0, ly0, cap = last
        if stamp - t0 > _PAIR_GAP:
            return None
        # the dead reckoning's motion since, turned from its frame into `map`
        turn = self._yaw - self._local_yaw
        c, s = math.cos(turn), math.sin(turn)
        lx, ly = self._local_x - lx0, self._local_y - ly0
        return (min(cap, ((east - e0) - (c * lx - s * ly)) ** 2),
                min(cap, ((north - n0) - (s * lx + c * ly)) ** 2))

    def _estimated_share(self, r: tuple[float, float, float],
                         pair: tuple[float, float] | None) -> float:
        """The bias's share of this fix's reported variance: 1 - white / reported, the white
        variance half the mean squared difference of the window with this fix's own pair in
        it (it joins for good once the fix is accepted); the prior `gps_bias_share` until
        that holds `_PAIRS_NEEDED` pairs."""
        window = self._white_sq
        joined = () if pair is None else pair
        # the squares the window would hold with the pair in: its oldest ones pushed out
        dropped = max(0, len(window) + len(joined) - 2 * self.params.gps_share_window)
        n = len(window) - dropped + len(joined)
        if n < 2 * min(_PAIRS_NEEDED, self.params.gps_share_window):
            return self._bias_share
        white = 0.5 * math.fsum(itertools.chain(itertools.islice(window, dropped, None),
                                                joined)) / n
        share = 1.0 - white / (0.5 * (r[0] + r[2]))
        return min(_MAX_SHARE, max(0.0, share))

    def _propagate_without_odometry(self, stamp: float) -> bool:
        """The random walk of GPS-only mode, when no odometry came within the timeout;
        True when odometry carries the position (nothing to do)."""
        odom = self._odometry
        if odom is not None and stamp - odom.stamp <= self.params.odometry_timeout:
            return True
        p = self.params
        if self._noise_added_to is not None and stamp > self._noise_added_to:
            dt = stamp - self._noise_added_to
            if p.gps_only_speed_noise > 0.0 and self._initialised and self._gyro_carries(stamp):
                self._coast(dt)
            else:
                self._coasting = False
                q = p.gps_only_process_noise * dt
                pm = self._covariance
                pm[0][0] += q
                pm[1][1] += q
                if not self._gyro_carries(stamp):
                    pm[2][2] += p.gps_only_yaw_noise * dt
        self._noise_added_to = stamp
        self._walked = odom is not None
        return False

    def _coast(self, dt: float) -> None:
        """GPS-only motion with the speed state v (m/s along the heading): x += v cos(yaw) dt,
        y += v sin(yaw) dt, v a random walk (`gps_only_speed_noise`). The speed joins at the
        first step, and starts again from its prior whenever odometry or the random walk
        carried the step before (its last value says nothing about the speed now)."""
        p = self.params
        pm = self._covariance
        k = self._speed_at
        if k is None:
            k = self._speed_at = len(pm)
            for row in pm:
                row.append(0.0)
            pm.append([0.0] * (k + 1))
        if not self._coasting:
            self._speed = 0.0
            pm[k][:] = [0.0] * len(pm)
            for row in pm:
                row[k] = 0.0
            pm[k][k] = _SPEED_PRIOR
            self._coasting = True
        v, yaw = self._speed, self._yaw
        cdt, sdt = math.cos(yaw) * dt, math.sin(yaw) * dt
        mx, my = v * cdt, v * sdt
        # P = F P F^T, F the identity but for d(x, y)/d(yaw) = (-my, mx) and d(x, y)/dv =
        # (cos, sin) dt: a row and a column op
        r0, r1, r2, rk = pm[0], pm[1], pm[2], pm[k]
        for j in range(len(pm)):
            r0[j] += cdt * rk[j] - my * r2[j]
            r1[j] += sdt * rk[j] + mx * r2[j]
        for row in pm:
            row[0] += cdt * row[k] - my * row[2]
            row[1] += sdt * row[k] + mx * row[2]
        side = p.gps_only_side_noise * dt
        r0[0] += side
        r1[1] += side
        rk[k] += p.gps_only_speed_noise * p.gps_only_speed_noise * dt
        self._x += mx
        self._y += my
        lc, ls = math.cos(self._local_yaw), math.sin(self._local_yaw)
        self._local_x += v * lc * dt
        self._local_y += v * ls * dt

    def _step_late_states(self, steps: Sequence[float]) -> None:
        """An update's steps of the late states (index _N on, in the order they joined)."""
        for i, d in enumerate(steps, _N):
            if i == self._axis_at:
                self._axis += d
            elif i == self._speed_at:
                self._speed += d

    def _reset_to_fix(self, stamp: float, east: float, north: float,
                      rw: tuple[float, float, float]) -> None:
        """Position from a fix alone: p = fix - bias, the bias at its prior (mean 0, B), so
        P_pp = R_white + B and P_pb = -B; the yaw and its variance kept, cross terms zero."""
        (b00, b01), (b10, b11) = self._bias_covariance
        self._x, self._y = east, north
        self._bias_east = self._bias_north = 0.0
        pm = self._covariance
        # the heading and the gyro's states keep their block (yaw, bias, scale), and so do
        # the late states (the axis, the speed) with them
        (t2, t5, t6), (_, g5, g6), (_, _, k6) = ((pm[i][2], pm[i][5], pm[i][6]) for i in (2, 5, 6))
        covariance = [[rw[0] + b00, rw[1] + b01, 0.0, -b00, -b01, 0.0, 0.0],
                      [rw[1] + b10, rw[2] + b11, 0.0, -b10, -b11, 0.0, 0.0],
                      [0.0, 0.0, t2, 0.0, 0.0, t5, t6],
                      [-b00, -b01, 0.0, b00, b01, 0.0, 0.0],
                      [-b10, -b11, 0.0, b10, b11, 0.0, 0.0],
                      [0.0, 0.0, t5, 0.0, 0.0, g5, g6],
                      [0.0, 0.0, t6, 0.0, 0.0, g6, k6]]
        late = [[0.0, 0.0, pm[e][2], 0.0, 0.0, pm[e][5], pm[e][6], *pm[e][_N:]]
                for e in range(_N, len(pm))]
        for i, row in enumerate(covariance):
            row.extend(r[i] for r in late)
        covariance.extend(late)
        self._covariance = covariance
        self._after_reset(stamp)

    def _after_reset(self, stamp: float) -> None:
        """The position is known from here: no run of rejections, noise added from now."""
        self._initialised = True
        self._gps_run = None
        self._noise_added_to = stamp


def _agrees(run: _Run, innovation: tuple[float, float], r: tuple[float, float, float],
            prior: tuple[float, float], gate: float, angular: bool) -> bool:
    """Whether a rejected update's innovation matches the run's first (module docstring)."""
    ax = innovation[0] - run.innovation[0]
    gx = max(prior[0] - run.prior[0], 0.0)
    if angular:
        ax = _wrap(ax)
        return ax * ax <= gate * (r[0] + run.covariance[0] + gx)
    ay = innovation[1] - run.innovation[1]
    gy = max(prior[1] - run.prior[1], 0.0)
    return _mahalanobis_squared(ax, ay, r[0] + run.covariance[0] + gx, r[1] + run.covariance[1],
                           r[2] + run.covariance[2] + gy) <= gate


def _finite(what: str, *values: float) -> tuple[float, ...]:
    """The values as floats, or PoseFilterError if one is not a finite number."""
    try:
        out = tuple(map(float, values))
    except (TypeError, ValueError, OverflowError):
        raise PoseFilterError(f'{what} must be numbers, got {values!r}') from None
    if not all(map(math.isfinite, out)):
        raise PoseFilterError(f'{what} must be finite, got {values!r}')
    return out


def _position(what: str, *values: float) -> tuple[float, ...]:
    """Coordinates as floats, or PoseFilterError beyond MAX_COORDINATE (an odometry pose at
    1e308 m overflowed the covariance to inf and NaN for the rest of the run)."""
    out = _finite(what, *values)
    if not all(abs(v) <= MAX_COORDINATE for v in out):
        raise PoseFilterError(f'{what} must be within {MAX_COORDINATE:g} m of the origin, '
                              f'got {values!r}')
    return out


def _semidefinite_3x3(cov: Any, what: str) -> tuple[float, ...]:
    """A 3x3 positive semi-definite covariance as (xx, xy, xt, yy, yt, tt).

    Rows of numbers are unpacked by hand: through np.asarray the check would cost more than
    the prediction it guards.
    """
    try:
        (xx, xy, xt), (yx, yy, yt), (tx, ty, tt) = (
            cov.tolist() if isinstance(cov, np.ndarray) else cov)
        xx, xy, xt, yx, yy = float(xx), float(xy), float(xt), float(yx), float(yy)
        yt, tx, ty, tt = float(yt), float(tx), float(ty), float(tt)
    except (TypeError, ValueError):
        raise PoseFilterError(f'{what} must be a 3x3 matrix of numbers, got {cov!r}') from None
    values = (xx, xy, xt, yx, yy, yt, tx, ty, tt)
    if not all(map(math.isfinite, values)):
        raise PoseFilterError(f'{what} must be finite, got {values}')
    tol = _MATRIX_TOLERANCE * max(abs(xx), abs(yy), abs(tt))
    if abs(xy - yx) > tol or abs(xt - tx) > tol or abs(yt - ty) > tol:
        raise PoseFilterError(f'{what} must be symmetric, got {values}')
    c6 = (xx, xy, xt, yy, yt, tt)
    if not _is_semidefinite(c6):
        raise PoseFilterError(f'{what} must be positive semi-definite, got {values}')
    return c6


def _definite_2x2(cov: Any, what: str) -> tuple[float, float, float]:
    """A 2x2 positive definite covariance as (xx, xy, yy), unpacked by hand (as 3x3)."""
    try:
        (xx, xy), (yx, yy) = cov.tolist() if isinstance(cov, np.ndarray) else cov
        xx, xy, yx, yy = float(xx), float(xy), float(yx), float(yy)
    except (TypeError, ValueError):
        raise PoseFilterError(f'{what} must be a 2x2 matrix of numbers, got {cov!r}') from None
    isfinite = math.isfinite
    if not (isfinite(xx) and isfinite(xy) and isfinite(yx) and isfinite(yy)):
        raise PoseFilterError(f'{what} must be finite, got {(xx, xy, yx, yy)}')
    if abs(xy - yx) > _MATRIX_TOLERANCE * max(abs(xx), abs(yy)):
        raise PoseFilterError(f'{what} must be symmetric, got {(xx, xy, yx, yy)}')
    if not (xx > 0.0 and yy > 0.0 and xx * yy - xy * xy > 0.0):
        raise PoseFilterError(f'{what} must be positive definite, got {(xx, xy, yx, yy)}')
    return (xx, xy, yy)


def _is_semidefinite(c: tuple[float, ...]) -> bool:
    """Whether a symmetric 3x3 (xx, xy, xt, yy, yt, tt) is PSD: all principal minors >= 0."""
    xx, xy, xt, yy, yt, tt = c
    scale = max(xx, yy, tt, 0.0)
    tol = _MATRIX_TOLERANCE * scale
    if min(xx, yy, tt) < -tol:
        return False
    tol2 = tol * scale
    if xx * yy - xy * xy < -tol2 or xx * tt - xt * xt < -tol2 or yy * tt - yt * yt < -tol2:
        return False
    det = xx * (yy * tt - yt * yt) - xy * (xy * tt - yt * xt) + xt * (xy * yt - yy * xt)
    return det >= -tol2 * scale


def _propagated(c: tuple[float, ...], mx: float, my: float) -> tuple[float, ...]:
    """F P F^T for the composition Jacobian F = [[1, 0, -my], [0, 1, mx], [0, 0, 1]]."""
    xx, xy, xt, yy, yt, tt = c
    return (xx - 2.0 * my * xt + my * my * tt,
            xy + mx * xt - my * yt - mx * my * tt,
            xt - my * tt,
            yy + 2.0 * mx * yt + mx * mx * tt,
            yt + mx * tt,
            tt)


def _rotated(c: tuple[float, ...], cos_a: float, sin_a: float) -> tuple[float, ...]:
    """G Q G^T for G = the rotation by a on (x, y), identity on yaw."""
    xx, xy, xt, yy, yt, tt = c
    cc, ss, cs = cos_a * cos_a, sin_a * sin_a, cos_a * sin_a
    return (cc * xx - 2.0 * cs * xy + ss * yy,
            cs * (xx - yy) + (cc - ss) * xy,
            cos_a * xt - sin_a * yt,
            ss * xx + 2.0 * cs * xy + cc * yy,
            sin_a * xt + cos_a * yt,
            tt)


def _mahalanobis_squared(nx: float, ny: float, sxx: float, sxy: float, syy: float) -> float:
    """v^T S^-1 v for a 2-vector and a symmetric positive definite 2x2 S."""
    det = sxx * syy - sxy * sxy
    return (nx * nx * syy - 2.0 * nx * ny * sxy + ny * ny * sxx) / det
