"""The glue between messages and the CSOM core, shared by the live node and offline replay.

`ObservationAssembler` keeps the little state observations need (the datum, the last pose,
the yaw, the latest IR readings) and turns each message into a list of `Observation`s, or a
`Rejection` that it also counts. The live mapper node calls `on_*` from its callbacks; `csom
replay` calls the same methods in bag order; so the same messages in the same order give the
same observations, hence the same map. Pure Python, deterministic, no clock of its own:
every observation carries its message's header stamp.

Decisions (the paper is silent on these):

- Pose: 'fused' (the default: a `PoseEstimator`, the pipeline's EKF in
  csom_mapper/pipeline/pose_filter.py, fuses wheel odometry, GPS fixes in local ENU weighted
  by their covariance, and IMU yaw; the position is its estimate, on the ground plane, z = 0),
  'gps' (NavSatFix -> local ENU metres around the datum, each fix as it comes: the raw
  pipeline), 'odometry' (nav_msgs/Odometry pose, metres in its frame) or 'pose'
  (geometry_msgs/PoseStamped). The datum is the constructor's, else the first valid fix, so
  the entrance is at (0, 0, 0). Messages of the other sources are ignored (an empty list, no
  rejection). A fix without altitude (NaN, which NavSatFix allows) is taken at the datum's
  altitude. In 'fused', the robot starts at the entrance (the map's origin, node 0): the
  estimator starts there when the datum is known; with the first fix as datum that is the
  same point. A fix the estimator gates out (Mahalanobis distance) is counted as the
  rejection 'gps_outlier'; a fix without covariance (COVARIANCE_TYPE_UNKNOWN) is taken with
  `gps_fallback_sigma`; an IMU without orientation covariance with `yaw_fallback_sigma`.
- The IMU in 'fused' (`imu_mode`, robot_localization's `imuN_differential` and
  `imuN_relative`): 'differential' (the default) gives the estimator the change of the IMU's
  yaw since its previous message as a turn (`predict_turn`; the filter estimates the gyro's
  bias), and its first yaw as the heading at the start unless `imu_relative`; 'rate'
  integrates angular_velocity.z by the trapezoid; 'absolute' fuses the yaw as a measurement
  of the heading (relative: its change since the first reading, added to the heading then).
  An IMU whose first message has no orientation (orientation_covariance[0] -1) is taken as
  'rate'. The mode is fixed at the IMU's first message and said once (`notes`, logged);
  `imu_usage` counts the messages by how they were taken; a later message without what the
  mode needs is refused ('imu_no_orientation', 'imu_no_rate').
- A magnetometer's heading (`on_heading`, topic imu/heading: a 9-axis IMU's absolute yaw) in
  'fused' is an absolute heading measurement the estimator gates (`update_heading`); a
  refused one is counted as 'heading_outlier'. Other pose sources ignore it.
- Obstacles: when a set of IR readings completes and the yaw is known, every finite reading
  gives the point it hit, pose + R(yaw + angle) (offset + range) with the sensors' angles and
  offset (`ir_angles`, `ir_offset`; the contract's robot by default, none for other sensor
  counts), emitted as an `ObstacleSighting` before the waypoint observation; the core keeps
  them as evidence against edges through them (csom_mapper/core/som.py).
- Walls (`wall_heading`, 'fused' only): after those observations the same readings, as
  distances from base_link (None where nothing was hit), go with the estimator's
  dead-reckoning pose to the wall finder (csom_mapper/core/wall_heading.py); each wall it
  completes is a heading for `update_wall_heading`, and the position is taken again. Without
  odometry there is no dead reckoning and no wall. The learnt axes are said once, and go to
  the estimator as a state of its own (`learn_wall_axis`); the finder then follows the
  estimator's axis (`follow`).
- Continuity: every observation says whether the pose moved continuously since the one
  before (`Observation.continuous`). In 'fused' it is False right after the estimator was
  re-initialised (a jump of the estimate, which must link nothing), and observations are
  `tracked` (the filter's continuity is the whole jump test); in the other sources it is
  always True, they are not tracked, and the core's `max_step` is the only jump test.
- Free space ('ir'): the latest reading of each IR sensor is kept; when every sensor has a
  reading newer than the last free-space observation and a pose is known, one WAYPOINT
  observation is emitted at the robot's position with confidence 1 - gamma, gamma = the
  mean Khepera-style reading (msg_defs.parsers.normalised_range). The check runs after
  every IR reading and every pose update; the stamp is that of the message that completed
  the set. A reading stamped after it stays fresh for the next set: applied out of stamp
  order (the session's idle flush can apply one topic ahead of another), it would else be
  spent on this set and the next would never complete. ('pose'): each pose update emits a
  WAYPOINT with `default_free_confidence` (for bags with a pose source but no IR, such as
  the GPS-only bags); IR is then ignored.
- Victims: one VICTIM observation per detection point with the detector's confidence, at
  the robot's position ('robot', the paper) or at pose + Rz(yaw) (x, y, z) ('projected';
  the cloud is in the robot frame, z is added to the robot's height). Yaw comes from the
  pose source's orientation when it has one (odometry, pose), else from the latest IMU.
  An empty cloud gives no observation. Detections before any pose: Rejection('no_pose');
  projected without any yaw: Rejection('no_yaw').
- Where the camera looked (negative evidence): once a `camera/camera_info` has
  been received (its pinhole is kept; CameraInfo is static on a real camera and comes with
  every frame in the sim), every detection cloud, empty or not, with a pose and a yaw also
  gives a `CameraSighting`, after its VICTIM observations: the view of a level camera at
  pose + Rz(yaw) `camera_mount` (contract.CAMERA_MOUNT: no TF on a pip install, as for the
  IR geometry) looking along the yaw, and every point of the cloud projected as above (of
  any confidence, in either victim mode). The cloud is the frame: the CameraInfo's stamp
  need not match it.
- The person model (msg_defs.person): each detection's measured span and top (the cloud's
  optional fields) are size evidence, weighed by the view's quality (its distance from the
  camera `camera_mount` and the CameraInfo's focal length give the expected error, the
  detector's confidence and the distance of its extent to the image's side edge the
  weight) and summed by place in the map frame (projected with the pose and yaw in either
  victim mode). A detection where that evidence is against a person gives no observation
  and is counted as Rejection('not_a_person'), one per detection; the cloud's other
  detections are used. It is left out of the frame's CameraSighting too, so the frame counts
  as "looked and saw nobody" there: a victim node on it is in view and unseen, and loses
  support. A refused detection that its view alone measures larger than a person refutes
  the nodes near it (the sighting's `refuted`). `person=None` turns the gate off.

The options are one `AssemblerOptions`, checked once when it is made: the specs of its fields
are mapper_node's session settings of those names (csom_mapper.pipeline.settings lists them),
so their ranges, help and defaults are written here alone.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, Protocol

from csom_mapper.core.checks import check_datum
from csom_mapper.core.errors import ObservationError
from csom_mapper.core.geodesy import Datum, EnuFrame
from csom_mapper.core.observation import CameraSighting, NodeClass, Observation, ObstacleSighting
from csom_mapper.core.param_spec import check_fields, param_field, spec_field
from csom_mapper.core.params import (
    FREE_SPACE_SOURCES,
    POSE_SOURCES,
    VICTIM_POSITION_MODES,
    CsomParams,
)
from csom_mapper.core.victims import camera_view
from msg_defs import parsers
from msg_defs.contract import CAMERA_MOUNT, IR_ANGLES, IR_COUNT, IR_KEYS, IR_OFFSET
from msg_defs.detection3d import DEFAULT_PERSON_CLASS, parse_detection3d_array
from msg_defs.parsers import Rejection, RejectionCounter
from msg_defs.person import DEFAULT_PERSON, NOT_A_PERSON, PersonModel, SizeMemory

__all__ = ['FREE_SPACE_SOURCES', 'IMU_MODES', 'POSE_SOURCES', 'VICTIM_MODES',
           'AssemblerOptions', 'ObservationAssembler']

_LOG = logging.getLogger(__name__)

VICTIM_MODES: Final = VICTIM_POSITION_MODES  # the choices live in csom_mapper.core.params
IMU_MODES: Final = ('differential', 'rate', 'absolute')

Result = list[Observation | ObstacleSighting | CameraSighting] | Rejection
#: The start's standard deviation (m) when the datum is known: the robot is put down at the
#: entrance, within a few centimetres.
START_SIGMA: Final = 0.05


@dataclass(frozen=True, slots=True)
class AssemblerOptions:
    """How messages become observations; the defaults are mapper_node's, and a bad value
    raises ValueError naming it.

    `victim_mode` is the map's victim_position_mode; `ir_keys` name the IR sensors (the
    contract's by default); `datum` None is the first valid fix; `ir_angles` None is the
    contract's for its four sensors, none for another count; `camera_mount` is where the
    camera sits on base_link (m); `person` the person model (msg_defs.person), None = no gate.
    """

    pose_source: str = param_field(
        'fused', "where the robot's position comes from: 'fused' (wheel odometry, GPS and IMU "
        'yaw in an EKF, csom_mapper/pipeline/pose_filter.py; GPS alone when there is no '
        "odometry), 'gps' (each NavSatFix as it comes), 'odometry' or 'pose' (PoseStamped)",
        choices=POSE_SOURCES)
    victim_mode: str = spec_field(CsomParams.spec('victim_position_mode'))
    ir_keys: tuple[str, ...] = IR_KEYS
    datum: tuple[float, float, float] | None = None
    free_space_from: str = param_field(
        'ir', "'ir': one free-space observation per set of IR readings; 'pose': every pose is "
        'free space', choices=FREE_SPACE_SOURCES)
    default_free_confidence: float = param_field(
        1.0, "free-space confidence of a pose when free_space_from is 'pose' (no IR)",
        low=0.0, high=1.0)
    clamp_ranges: bool = param_field(
        False, 'take finite ranges outside [min, max] as +/-inf (sensors not following REP 117)')
    gps_fallback_sigma: float = param_field(
        3.0, "GPS standard deviation (m) for 'fused' when a NavSatFix has no covariance "
        '(COVARIANCE_TYPE_UNKNOWN)', low=0.0, low_open=True)
    yaw_fallback_sigma: float = param_field(
        0.3, "IMU yaw standard deviation (rad) for 'fused' when an Imu has no orientation "
        'covariance', low=0.0, low_open=True)
    imu_mode: str = param_field(
        'differential', "how 'fused' uses the IMU (robot_localization's imuN_differential): "
        "'differential', the change of its yaw between messages turns the heading (an "
        "integrated gyro's drift is a bias the filter estimates); 'rate', its angular_velocity.z "
        "integrated does; 'absolute', its yaw is a measurement of the heading (a drift-free "
        "IMU, its heading referenced to a magnetometer). An IMU without orientation is taken "
        "as 'rate'",
        choices=IMU_MODES)
    imu_relative: bool = param_field(
        False, "the IMU's yaw has no fixed zero (robot_localization's imuN_relative): it is "
        "taken relative to its first reading ('absolute'), and that reading does not set the "
        "heading ('differential'); false: its yaw is ENU, the first reading sets the heading")
    ir_angles: tuple[float, ...] | None = None
    ir_offset: float = param_field(
        IR_OFFSET, 'distance (m) from base_link at which the IR ranges start', low=0.0)
    camera_mount: tuple[float, float, float] = CAMERA_MOUNT
    person: PersonModel | None = DEFAULT_PERSON
    person_class: str = param_field(
        DEFAULT_PERSON_CLASS, "the class_id of a person in vision_msgs/Detection3DArray "
        "detections: only hypotheses of it count (msg_defs/detection3d.py; a PointCloud2's "
        'points are all persons)')

    def __post_init__(self) -> None:
        """The fields with a spec checked by it; the IR keys, angles, datum and camera mount
        checked and made tuples of str and float."""
        check_fields(self)
        keys = tuple(str(k) for k in self.ir_keys)
        if not keys or len(set(keys)) != len(keys):
            raise ValueError(f'IR keys must be a non-empty list of distinct names: {keys}')
        given = self.ir_angles
        angles = tuple(float(a) for a in (
            given if given is not None else IR_ANGLES if len(keys) == IR_COUNT else ()))
        if angles and len(angles) != len(keys):
            raise ValueError(f'ir_angles must give one angle per IR sensor ({len(keys)}), '
                             f'got {len(angles)}')
        if not all(math.isfinite(a) for a in angles):
            raise ValueError(f'ir_angles must be finite, got {angles}')
        mount = tuple(float(v) for v in self.camera_mount)
        if len(mount) != 3 or not all(math.isfinite(v) for v in mount):
            raise ValueError(f'camera_mount must be 3 finite numbers (m), '
                             f'got {self.camera_mount!r}')
        object.__setattr__(self, 'ir_keys', keys)
        object.__setattr__(self, 'ir_angles', angles)
        object.__setattr__(self, 'datum', check_datum(self.datum))
        object.__setattr__(self, 'camera_mount', mount)


class UpdateOutcome(Protocol):
    """What an estimator says of one fix or yaw: taken, and whether it re-initialised."""

    @property
    def accepted(self) -> bool: ...

    @property
    def reset(self) -> bool: ...


class PlanarEstimate(Protocol):
    """An estimator's belief: position (m) and yaw (rad) in `map`."""

    @property
    def x(self) -> float: ...

    @property
    def y(self) -> float: ...

    @property
    def yaw(self) -> float: ...

    @property
    def stamp(self) -> float | None: ...

    @property
    def cov(self) -> Sequence[Sequence[float]]: ...


class WallHeadingFinder(Protocol):
    """Walls from the IR's hits and the heading each measures (csom_mapper/core/
    wall_heading.py)."""

    @property
    def axis(self) -> float | None: ...

    @property
    def walls(self) -> int: ...

    @property
    def learnt(self) -> bool: ...

    @property
    def axis_variance(self) -> float: ...

    def follow(self, axis: float) -> None: ...

    def observe(self, stamp: float, local: tuple[float, float, float],
                hits: list[tuple[str, float, float | None]], map_yaw: float,
                yaw_variance: float) -> Sequence[Any]: ...


class WallMapper(Protocol):
    """The walls seen, kept in `map`, and the offset a wall seen again measures
    (csom_mapper/core/wall_map.py)."""

    def observe(self, stamp: float, direction: float, centre: tuple[float, float],
                half_span: float, robot: tuple[float, float], variance: float) -> Any: ...

    @property
    def matched(self) -> int: ...


class PoseEstimator(Protocol):
    """A planar pose filter (the pipeline's `PoseFilter`); raises ValueError on bad input."""

    def start_at(self, stamp: float, x: float, y: float, variance: float) -> None: ...

    def predict_odometry(self, stamp: float, x: float, y: float, yaw: float,
                         cov: Sequence[Sequence[float]] | None = None) -> None: ...

    def update_gps(self, stamp: float, east: float, north: float,
                   cov: Sequence[Sequence[float]]) -> UpdateOutcome: ...

    def update_yaw(self, stamp: float, yaw: float, variance: float) -> UpdateOutcome: ...

    def update_heading(self, stamp: float, yaw: float, variance: float) -> UpdateOutcome: ...

    def update_wall_heading(self, stamp: float, yaw: float, variance: float,
                            axis: float | None = None) -> UpdateOutcome: ...

    def learn_wall_axis(self, axis: float, variance: float) -> None: ...

    def update_wall_offset(self, stamp: float, normal: float, innovation: float,
                           variance: float) -> UpdateOutcome: ...

    def wall_axis(self) -> tuple[float, float] | None: ...

    def predict_turn(self, stamp: float, turn: float) -> bool: ...

    def state(self) -> PlanarEstimate: ...

    def local_pose(self) -> tuple[float, float, float] | None: ...


class OdometryPose(Protocol):
    """An odometry pose in `odom` to predict with, and its (x, y, yaw) covariance or None."""

    @property
    def stamp(self) -> float: ...

    @property
    def x(self) -> float: ...

    @property
    def y(self) -> float: ...

    @property
    def yaw(self) -> float: ...

    @property
    def cov(self) -> Sequence[Sequence[float]] | None: ...


class OdometryFieldChooser(Protocol):
    """Which fields of an Odometry are used, the twist integrated (the pipeline's
    `OdometryFields`, csom_mapper/pipeline/twist_odometry.py)."""

    @property
    def uses_twist(self) -> bool: ...

    def step(self, pose: parsers.PoseReading | Rejection,
             twist: parsers.TwistReading | Rejection | None) -> OdometryPose | Rejection: ...

    def observe_fix(self, stamp: float, east: float, north: float, variance: float) -> None: ...


class ObservationAssembler:
    """Messages in, observations out; see the module docstring for every rule.

    `options` say how (AssemblerOptions); `pose_estimator` is required for 'fused';
    `odometry_fields` chooses the Odometry's fields for it (None: the pose, its increments).
    """

    def __init__(self, options: AssemblerOptions, *,
                 pose_estimator: PoseEstimator | None = None,
                 odometry_fields: OdometryFieldChooser | None = None,
                 wall_heading: WallHeadingFinder | None = None,
                 wall_map: WallMapper | None = None) -> None:
        if options.pose_source == 'fused' and pose_estimator is None:
            raise ValueError("pose_source 'fused' needs a pose_estimator")
        self.options = options
        self.ir_keys: tuple[str, ...] = options.ir_keys
        self._ir_angles = dict(zip(options.ir_keys, options.ir_angles or (), strict=False))
        self.person = options.person
        self._sizes = SizeMemory(
            options.person.memory_radius if options.person is not None else 0.0,
            options.person.evidence_max if options.person is not None else math.inf)
        self._camera: parsers.CameraIntrinsics | None = None
        self._range: dict[str, float] = {}
        self._range_stamp: dict[str, float] = {}
        self.rejections = RejectionCounter()
        self.emitted: dict[NodeClass, int] = {NodeClass.WAYPOINT: 0, NodeClass.VICTIM: 0}
        self.clamped_ranges = 0
        self._frame: EnuFrame | None = None
        if options.datum is not None:
            self._frame = EnuFrame(*options.datum)
        self.position: tuple[float, float, float] | None = None
        self._estimator = pose_estimator if options.pose_source == 'fused' else None
        self._odometry_fields = odometry_fields if self._estimator is not None else None
        self._walls = wall_heading if self._estimator is not None else None
        self._wall_map = wall_map if self._walls is not None else None
        self._axis_said = False
        self._gps_fallback_var = options.gps_fallback_sigma * options.gps_fallback_sigma
        self._yaw_fallback_var = options.yaw_fallback_sigma * options.yaw_fallback_sigma
        self._started = False
        self._continuous = True
        self._pose_yaw: float | None = None
        self._imu_yaw: float | None = None
        self._imu_use: str | None = None  # how the estimator takes the IMU, fixed at its first
        self._imu_zero: tuple[float, float] | None = None  # (first IMU yaw, heading then)
        self._imu_last: tuple[float, float | None, float | None] | None = None  # stamp, yaw, rate
        #: IMU messages by how the estimator took them (and 'heading_at_start', once)
        self.imu_usage: dict[str, int] = {}
        #: each choice made about the inputs, said once (and logged once)
        self.notes: list[str] = []
        self._gamma: dict[str, float] = {}
        self._fresh: set[str] = set()

    @property
    def wall_map(self) -> WallMapper | None:
        """The walls kept for the position (`wall_position`; None: off)."""
        return self._wall_map

    @property
    def wall_heading(self) -> WallHeadingFinder | None:
        """The wall finder the fused pose takes headings from (None: `wall_heading` off)."""
        return self._walls

    @property
    def imu_use(self) -> str | None:
        """How the estimator takes the IMU ('absolute', 'differential', 'rate'), fixed at
        its first message; None before one."""
        return self._imu_use

    def continue_from(self, previous: ObservationAssembler) -> None:
        """Take over a previous assembler's counts after a restarted stream, and let the
        first observation link nothing (the old stream's last pose is no step away)."""
        self.rejections = previous.rejections
        self.emitted = previous.emitted
        self.clamped_ranges = previous.clamped_ranges
        self._sizes = previous._sizes
        self.imu_usage = previous.imu_usage
        self.notes = previous.notes
        self._continuous = False

    def __repr__(self) -> str:
        return f'ObservationAssembler({self.options!r})'

    # -- state -----------------------------------------------------------------------------

    @property
    def datum(self) -> Datum | None:
        """The ENU origin (lat0, lon0, alt0): the constructor's, or the first valid fix."""
        return None if self._frame is None else self._frame.datum

    @property
    def yaw(self) -> float | None:
        """The robot's yaw (rad): the estimator's ('fused'), else the pose source's when it has
        one, else the IMU's."""
        if self._estimator is not None:
            return self._estimator.state().yaw if self.position is not None else None
        return self._pose_yaw if self._pose_yaw is not None else self._imu_yaw

    def _reject(self, rejection: Rejection) -> Rejection:
        self.rejections.add(rejection)
        return rejection

    def _observation(
        self, kind: NodeClass, position: tuple[float, float, float], conf: float, stamp: float,
        frame: float | None = None,
    ) -> Observation | Rejection:
        try:
            obs = Observation(kind, position, conf, stamp, self._continuous,
                              self._estimator is not None, frame)
        except ObservationError as exc:
            return self._reject(Rejection('observation_invalid', str(exc)))
        self.emitted[kind] += 1
        if kind is NodeClass.WAYPOINT:
            self._continuous = True  # a jump breaks one transition, the one it lands in
        return obs

    def _after_pose(self, stamp: float) -> Result:
        if self.options.free_space_from == 'pose':
            assert self.position is not None
            obs = self._observation(
                NodeClass.WAYPOINT, self.position, self.options.default_free_confidence, stamp
            )
            return obs if isinstance(obs, Rejection) else [obs]
        return self._try_free_space(stamp)

    def _try_free_space(self, stamp: float) -> Result:
        if self.position is None or len(self._fresh) < len(self.ir_keys):
            return []
        gamma = sum(self._gamma[k] for k in self.ir_keys) / len(self.ir_keys)
        # a reading newer than the one completing the set belongs to the next set (taken
        # early: an idle flush applied one topic ahead of another); it stays fresh for it
        ahead = self._range_stamp
        self._fresh = {k for k in self._fresh if ahead[k] > stamp}
        obs = self._observation(NodeClass.WAYPOINT, self.position, 1.0 - gamma, stamp)
        if isinstance(obs, Rejection):
            return obs
        hits = self._hits()
        if self._walls is not None:
            self._wall_headings()
        return [hits, obs] if hits is not None else [obs]

    def _wall_headings(self) -> None:
        """The latest IR readings to the wall finder; each wall it completes is a heading
        for the estimator (after this set's observations: they keep the pose they saw)."""
        assert self._estimator is not None and self._walls is not None
        est = self._estimator.state()
        local = self._estimator.local_pose()
        if est.stamp is None or local is None or not self._ir_angles:
            return
        offset = self.options.ir_offset
        hits = []
        for key, angle in self._ir_angles.items():
            r = self._range.get(key, math.inf)
            hits.append((key, angle, offset + max(r, 0.0) if math.isfinite(r) else None))
        held = self._estimator.wall_axis()
        if held is not None:  # a learnt axis as the filter now has it
            self._walls.follow(held[0])
        walls = self._walls.observe(est.stamp, local, hits, est.yaw, est.cov[2][2])
        for wall in walls:
            self._estimator.update_wall_heading(est.stamp, wall.yaw, wall.variance, wall.axis)
        if walls and self._wall_map is not None:
            self._wall_offsets(walls, local)
        if held is None and self._walls.learnt:
            axis = self._walls.axis
            assert axis is not None
            self._estimator.learn_wall_axis(axis, self._walls.axis_variance)
        if not self._axis_said and self._walls.axis is not None:
            self._axis_said = True
            self._note(f"walls: the building's axes at {math.degrees(self._walls.axis):.1f} "
                       f'deg, the heading held to its walls from here')
        if walls:
            est = self._estimator.state()
            self.position = (est.x, est.y, 0.0)

    def _wall_offsets(self, walls: Sequence[Any], local: tuple[float, float, float]) -> None:
        """Each wall, put in `map` by the pose now, to the wall map; a wall seen again is the
        position's offset along its normal for the estimator."""
        assert self._estimator is not None and self._wall_map is not None
        lx, ly, lyaw = local
        for wall in walls:
            est = self._estimator.state()
            stamp = est.stamp
            assert stamp is not None  # the caller had an estimate
            turn = est.yaw - lyaw
            c, s = math.cos(turn), math.sin(turn)
            ex, ey = wall.local_centre[0] - lx, wall.local_centre[1] - ly
            centre = (est.x + c * ex - s * ey, est.y + s * ex + c * ey)
            direction = wall.local_direction + turn
            nx, ny = -math.sin(direction), math.cos(direction)
            cov = est.cov
            variance = (nx * nx * cov[0][0] + 2.0 * nx * ny * cov[0][1]
                        + ny * ny * cov[1][1])
            found = self._wall_map.observe(stamp, direction, centre, wall.half_span,
                                           (est.x, est.y), variance)
            if found is not None:
                self._estimator.update_wall_offset(stamp, found.normal, found.innovation,
                                                   found.variance)

    def _hits(self) -> ObstacleSighting | None:
        """The points the latest IR readings hit, in the map frame (None: no yaw, no geometry)."""
        yaw = self.yaw
        if not self._ir_angles or yaw is None or self.position is None:
            return None
        px, py, _ = self.position
        points = []
        for key, angle in self._ir_angles.items():
            r = self._range.get(key, math.inf)
            if math.isfinite(r):
                d = self.options.ir_offset + max(r, 0.0)
                points.append((px + d * math.cos(yaw + angle), py + d * math.sin(yaw + angle)))
        return ObstacleSighting(tuple(points)) if points else None

    # -- pose sources ----------------------------------------------------------------------

    def on_navsatfix(self, msg: Any) -> Result:
        """sensor_msgs/NavSatFix: the pose ('gps'), or a fix for the estimator ('fused')."""
        if self._estimator is not None:
            return self._fuse_fix(msg)
        if self.options.pose_source != 'gps':
            return []
        fix = parsers.parse_navsatfix(msg)
        if isinstance(fix, Rejection):
            return self._reject(fix)
        self.position = self._to_enu(fix)
        return self._after_pose(fix.stamp)

    def _to_enu(self, fix: parsers.Fix) -> tuple[float, float, float]:
        """A fix in local ENU metres; the first valid fix is the datum unless one was given.
        A fix without altitude is taken at the datum's."""
        if self._frame is None:
            alt0 = fix.altitude if math.isfinite(fix.altitude) else 0.0
            self._frame = EnuFrame(fix.latitude, fix.longitude, alt0)
        alt = fix.altitude if math.isfinite(fix.altitude) else self._frame.datum.alt
        return self._frame.to_enu(fix.latitude, fix.longitude, alt)

    def _on_pose_reading(self, reading: parsers.PoseReading | Rejection) -> Result:
        if isinstance(reading, Rejection):
            return self._reject(reading)
        self.position = (reading.x, reading.y, reading.z)
        self._pose_yaw = reading.yaw
        return self._after_pose(reading.stamp)

    def on_odometry(self, msg: Any) -> Result:
        """nav_msgs/Odometry: the pose and yaw ('odometry'), or a motion for the estimator
        ('fused'); ignored otherwise."""
        if self._estimator is not None:
            return self._fuse_odometry(msg)
        if self.options.pose_source != 'odometry':
            return []
        return self._on_pose_reading(parsers.parse_odometry(msg))

    def on_pose(self, msg: Any) -> Result:
        """geometry_msgs/PoseStamped: the pose and yaw when pose_source='pose' (else ignored)."""
        if self.options.pose_source != 'pose':
            return []
        return self._on_pose_reading(parsers.parse_pose_stamped(msg))

    def on_imu(self, msg: Any) -> Result:
        """sensor_msgs/Imu: remembers the yaw (used when the pose source has none); in
        'fused' the estimator takes it as `imu_mode` says (see `_imu_mode`)."""
        reading = parsers.parse_imu(msg)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        if reading.yaw is not None:
            self._imu_yaw = reading.yaw
        if self._estimator is None:
            return []
        mode = self._imu_mode(reading)
        try:
            if mode == 'absolute':
                return self._imu_absolute(reading)
            return self._imu_turn(reading, mode)
        except ValueError as exc:
            return self._reject(Rejection('pose_filter', str(exc)))

    def _note(self, text: str) -> None:
        """Say a choice once: kept in `notes` and logged at INFO."""
        if text not in self.notes:
            self.notes.append(text)
            _LOG.info(text)

    def _imu_mode(self, reading: parsers.ImuReading) -> str:
        """How the estimator takes this IMU: `imu_mode`, or 'rate' for an IMU whose first
        message has no orientation (orientation_covariance[0] -1); fixed at the first message,
        said once."""
        if self._imu_use is None:
            mode = self.options.imu_mode
            if reading.yaw is None and mode != 'rate':
                mode = 'rate'
                self._note(f"IMU: no orientation (orientation_covariance[0] -1): its "
                           f"angular_velocity.z is integrated ('rate'), not imu_mode "
                           f"{self.options.imu_mode!r}")
            else:
                self._note(f'IMU: imu_mode {mode!r}'
                           + (', relative' if self.options.imu_relative else ''))
            self._imu_use = mode
        return self._imu_use

    def _count_imu(self, use: str) -> None:
        self.imu_usage[use] = self.imu_usage.get(use, 0) + 1

    def _imu_absolute(self, reading: parsers.ImuReading) -> Result:
        """The IMU's yaw as a measurement of the heading (relative: its change since the
        first reading, added to the heading then)."""
        assert self._estimator is not None
        if reading.yaw is None:
            return self._reject(Rejection('imu_no_orientation', "imu_mode 'absolute'"))
        yaw = reading.yaw
        if self.options.imu_relative:
            if self._imu_zero is None:
                self._imu_zero = (yaw, self._estimator.state().yaw)
            yaw = self._imu_zero[1] + (yaw - self._imu_zero[0])
        var = reading.yaw_variance or self._yaw_fallback_var
        outcome = self._estimator.update_yaw(reading.stamp, yaw, var)
        if not outcome.accepted:
            return self._reject(Rejection('yaw_outlier', 'gated out by the pose filter'))
        self._count_imu('absolute')
        if self.position is not None:
            return self._estimated(reading.stamp, outcome.reset, emit=False)
        return []

    def _imu_turn(self, reading: parsers.ImuReading, mode: str) -> Result:
        """The IMU's turn since its previous message as the estimator's heading motion:
        its yaw's change ('differential') or its rate integrated by the trapezoid ('rate').
        In 'differential' and not relative, the first reading sets the heading once (as
        robot_localization's navsat_transform_node takes its yaw from the IMU)."""
        assert self._estimator is not None
        if mode == 'differential' and reading.yaw is None:
            return self._reject(Rejection('imu_no_orientation', "imu_mode 'differential'"))
        if mode == 'rate' and reading.rate is None:
            return self._reject(Rejection('imu_no_rate', "imu_mode 'rate'"))
        last, stamp = self._imu_last, reading.stamp
        self._imu_last = (stamp, reading.yaw, reading.rate)
        if last is None:
            if mode == 'differential' and not self.options.imu_relative:
                assert reading.yaw is not None
                var = reading.yaw_variance or self._yaw_fallback_var
                outcome = self._estimator.update_yaw(stamp, reading.yaw, var)
                self._count_imu('heading_at_start')
                self._note('IMU: its first yaw sets the heading (imu_relative false)')
                if not outcome.accepted:
                    return self._reject(Rejection('yaw_outlier', 'gated out by the pose filter'))
            turn = 0.0
        elif mode == 'differential':
            assert reading.yaw is not None and last[1] is not None
            turn = math.remainder(reading.yaw - last[1], 2.0 * math.pi)
        else:
            assert reading.rate is not None and last[2] is not None
            turn = 0.5 * (reading.rate + last[2]) * (stamp - last[0])
        self._estimator.predict_turn(stamp, turn)
        self._count_imu(mode)
        if self.position is not None:
            return self._estimated(stamp, False, emit=False)
        return []

    def on_heading(self, msg: Any) -> Result:
        """sensor_msgs/Imu of a magnetometer heading (imu/heading): in 'fused' its yaw is an
        absolute heading measurement, gated ('heading_outlier'); ignored otherwise."""
        if self._estimator is None:
            return []
        reading = parsers.parse_imu(msg)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        if reading.yaw is None:
            return self._reject(Rejection('imu_no_orientation', 'a heading needs its yaw'))
        self._note('heading: the magnetometer yaw is fused, gated (update_heading)')
        var = reading.yaw_variance or self._yaw_fallback_var
        try:
            outcome = self._estimator.update_heading(reading.stamp, reading.yaw, var)
        except ValueError as exc:
            return self._reject(Rejection('pose_filter', str(exc)))
        if not outcome.accepted:
            return self._reject(Rejection('heading_outlier', 'gated out by the pose filter'))
        if self.position is not None:
            return self._estimated(reading.stamp, outcome.reset, emit=False)
        return []

    # -- the fused pose ----------------------------------------------------------------------

    def _start(self, stamp: float) -> Rejection | None:
        """With a known datum the robot starts at the entrance (the origin), see the module.

        A Rejection when the filter's time is already past `stamp` (the IMU moved it on and
        the first fix or odometry came later than the reorder window holds): not started yet.
        """
        if not self._started:
            if self._frame is not None and self._estimator is not None:
                try:
                    self._estimator.start_at(stamp, 0.0, 0.0, START_SIGMA * START_SIGMA)
                except ValueError as exc:
                    return Rejection('pose_filter', str(exc))
            self._started = True
        return None

    def _estimated(self, stamp: float, reset: bool, *, emit: bool = True) -> Result:
        """Take the estimator's position; a re-initialisation breaks continuity."""
        assert self._estimator is not None
        est = self._estimator.state()
        self.position = (est.x, est.y, 0.0)
        if reset:
            self._continuous = False
        return self._after_pose(stamp) if emit else []

    def _fuse_fix(self, msg: Any) -> Result:
        assert self._estimator is not None
        fix = parsers.parse_navsatfix(msg)
        if isinstance(fix, Rejection):
            return self._reject(fix)
        east, north, _ = self._to_enu(fix)
        if (late := self._start(fix.stamp)) is not None:
            return self._reject(late)
        cov = fix.covariance_diag
        vx = cov[0] if cov is not None and cov[0] > 0.0 else self._gps_fallback_var
        vy = cov[1] if cov is not None and cov[1] > 0.0 else self._gps_fallback_var
        if self._odometry_fields is not None:  # the automatic speed scale's chords
            self._odometry_fields.observe_fix(fix.stamp, east, north, max(vx, vy))
        try:
            outcome = self._estimator.update_gps(fix.stamp, east, north, ((vx, 0.0), (0.0, vy)))
        except ValueError as exc:
            return self._reject(Rejection('pose_filter', str(exc)))
        if not outcome.accepted:
            return self._reject(Rejection('gps_outlier', 'gated out by the pose filter'))
        return self._estimated(fix.stamp, outcome.reset)

    def _fuse_odometry(self, msg: Any) -> Result:
        assert self._estimator is not None
        chooser = self._odometry_fields
        if chooser is not None:
            return self._fuse_odometry_fields(msg, chooser)
        reading = parsers.parse_odometry(msg)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        if reading.yaw is None:
            return self._reject(Rejection('pose_nan', 'odometry without an orientation'))
        if (late := self._start(reading.stamp)) is not None:
            return self._reject(late)
        c = reading.planar_cov
        cov = None if c is None else ((c[0], c[1], c[2]), (c[3], c[4], c[5]), (c[6], c[7], c[8]))
        try:
            self._estimator.predict_odometry(reading.stamp, reading.x, reading.y, reading.yaw,
                                             cov)
        except ValueError as exc:
            return self._reject(Rejection('pose_filter', str(exc)))
        return self._estimated(reading.stamp, False)

    def _fuse_odometry_fields(self, msg: Any, chooser: OdometryFieldChooser) -> Result:
        """The Odometry's fields the chooser uses (its pose, its twist integrated), as the
        odometry pose the estimator predicts with."""
        assert self._estimator is not None
        twist = parsers.parse_odometry_twist(msg) if chooser.uses_twist else None
        step = chooser.step(parsers.parse_odometry(msg), twist)
        if isinstance(step, Rejection):
            return self._reject(step)
        if (late := self._start(step.stamp)) is not None:
            return self._reject(late)
        try:
            self._estimator.predict_odometry(step.stamp, step.x, step.y, step.yaw, step.cov)
        except ValueError as exc:
            return self._reject(Rejection('pose_filter', str(exc)))
        return self._estimated(step.stamp, False)

    # -- sensors ---------------------------------------------------------------------------

    def on_range(self, index_or_key: int | str, msg: Any) -> Result:
        """sensor_msgs/Range of IR sensor `index_or_key` (0-based index or key).

        Free space when every sensor has a fresh reading (free_space_from='ir'); ignored
        when free_space_from='pose'.
        """
        if isinstance(index_or_key, int) and not isinstance(index_or_key, bool):
            if not 0 <= index_or_key < len(self.ir_keys):
                return self._reject(
                    Rejection('unknown_ir_sensor', f'index {index_or_key} of {len(self.ir_keys)}')
                )
            key = self.ir_keys[index_or_key]
        else:
            key = str(index_or_key)
            if key not in self.ir_keys:
                return self._reject(
                    Rejection('unknown_ir_sensor', f'key {key!r} not in {list(self.ir_keys)}')
                )
        if self.options.free_space_from != 'ir':
            return []
        reading = parsers.parse_range(msg, clamp=self.options.clamp_ranges)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        if reading.clamped:
            self.clamped_ranges += 1
        self._gamma[key] = reading.gamma
        self._range[key] = reading.range
        self._range_stamp[key] = reading.stamp
        self._fresh.add(key)
        return self._try_free_space(reading.stamp)

    def on_camera_info(self, msg: Any) -> Result:
        """sensor_msgs/CameraInfo: the camera's pinhole, for the views of later frames."""
        info = parsers.parse_camera_info(msg)
        if isinstance(info, Rejection):
            return self._reject(info)
        self._camera = info
        return []

    def _sighting(self, cloud: parsers.DetectionCloud,
                  refuted: tuple[tuple[float, float], ...] = ()) -> CameraSighting | None:
        """Where the camera looked for this cloud, where its points landed, and where the
        detections measured larger than a person were (`refuted`, from `_people`; None: no
        CameraInfo, pose or yaw yet)."""
        cam, yaw = self._camera, self.yaw
        if cam is None or yaw is None or self.position is None:
            return None
        px, py, pz = self.position
        c, s = math.cos(yaw), math.sin(yaw)
        mx, my, mz = self.options.camera_mount
        view = camera_view(px + c * mx - s * my, py + s * mx + c * my, pz + mz, yaw,
                           width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy,
                           cx=cam.cx, cy=cam.cy)
        points = tuple((px + c * d.x - s * d.y, py + s * d.x + c * d.y, pz + d.z)
                       for d in cloud.points)
        radius = self.person.memory_radius if self.person is not None and refuted else 0.0
        return CameraSighting(view, points, cloud.stamp, refuted, radius)

    def _people(self, cloud: parsers.DetectionCloud
                ) -> tuple[parsers.DetectionCloud, tuple[tuple[float, float], ...]]:
        """The cloud without the detections the person model refuses (each counted): those
        where the size evidence gathered near them (this view's included) is against a
        person; and the ground points of the refused ones that refute (this view measured
        them larger than a person). Without a pose and yaw each view stands alone."""
        person = self.person
        if person is None or not cloud.points:
            return cloud, ()
        mx, my, mz = self.options.camera_mount
        cam = self._camera
        focal = None if cam is None else min(cam.fx, cam.fy)
        where = self._map_points(cloud)
        kept = []
        refuted = []
        for i, d in enumerate(cloud.points):
            distance = math.dist((d.x, d.y, d.z), (mx, my, mz))
            too_large = person.rejection(d, distance, focal)
            seen = person.evidence(d, distance, focal, self._edge_gap(d))
            log_odds = seen.amount if where is None else self._sizes.add(where[i], seen)
            if log_odds >= 0.0:
                kept.append(d)
                continue
            self.rejections.add(too_large if too_large is not None else Rejection(
                NOT_A_PERSON, f'size evidence {log_odds:.2f} against a person here'))
            if where is not None and too_large is not None:
                refuted.append(where[i])
        if len(kept) == len(cloud.points):
            return cloud, tuple(refuted)
        return cloud._replace(points=tuple(kept)), tuple(refuted)

    def _edge_gap(self, d: parsers.Detection) -> float:
        """Pixels between the detection's extent (its point's column, +- half its span) and
        the nearer side edge of the image (<= 0: cut by it); inf before a CameraInfo or for a
        point not ahead of the camera."""
        cam = self._camera
        mx, my, _ = self.options.camera_mount
        forward = d.x - mx
        if cam is None or forward <= 0.0:
            return math.inf
        column = cam.cx - cam.fx * (d.y - my) / forward
        half = 0.0 if d.span is None else 0.5 * d.span * cam.fx / forward
        return min(column - half + 0.5, cam.width - 0.5 - (column + half))

    def _map_points(self, cloud: parsers.DetectionCloud) -> list[tuple[float, float]] | None:
        """The cloud's detections on the map's ground plane (projected), None without a pose
        or a yaw."""
        yaw = self.yaw
        if self.position is None or yaw is None:
            return None
        px, py, _ = self.position
        c, s = math.cos(yaw), math.sin(yaw)
        return [(px + c * d.x - s * d.y, py + s * d.x + c * d.y) for d in cloud.points]

    def on_detections(self, msg: Any) -> Result:
        """sensor_msgs/PointCloud2 of detections, or a vision_msgs/Detection3DArray (read as
        the same cloud, msg_defs/detection3d.py): one VICTIM observation per point the person
        model takes for a person, then the frame's CameraSighting (once a CameraInfo is
        known) with those points only."""
        if hasattr(msg, 'detections'):  # a Detection3DArray; a PointCloud2 has no such field
            cloud = parse_detection3d_array(msg, self.options.person_class,
                                            self.options.camera_mount)
        else:
            cloud = parsers.parse_detections(msg)
        if isinstance(cloud, Rejection):
            return self._reject(cloud)
        cloud, refuted = self._people(cloud)
        if not cloud.points:
            sighting = self._sighting(cloud, refuted)
            return [] if sighting is None else [sighting]
        if self.position is None:
            return self._reject(
                Rejection('no_pose', f'{len(cloud.points)} detections before any pose')
            )
        px, py, pz = self.position
        if self.options.victim_mode == 'robot':
            positions = [self.position] * len(cloud.points)
        else:
            yaw = self.yaw
            if yaw is None:
                return self._reject(Rejection('no_yaw', 'projected mode needs a yaw'))
            c = math.cos(yaw)
            s = math.sin(yaw)
            positions = [
                (px + c * d.x - s * d.y, py + s * d.x + c * d.y, pz + d.z) for d in cloud.points
            ]
        out: list[Observation | ObstacleSighting | CameraSighting] = []
        for d, pos in zip(cloud.points, positions, strict=True):
            obs = self._observation(NodeClass.VICTIM, pos, d.confidence, cloud.stamp,
                                    cloud.stamp)  # the cloud is the camera frame
            if isinstance(obs, Rejection):
                return obs
            out.append(obs)
        sighting = self._sighting(cloud, refuted)
        if sighting is not None:
            out.append(sighting)
        return out
