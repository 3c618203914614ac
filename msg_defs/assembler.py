"""The glue between messages and the CSOM core, shared by the live node and offline replay.

`ObservationAssembler` keeps the little state observations need (the datum, the last pose,
the yaw, the latest IR readings) and turns each message into a list of `Observation`s, or a
`Rejection` that it also counts. The live mapper node calls `on_*` from its callbacks; `csom
replay` calls the same methods in bag order; so the same messages in the same order give the
same observations, hence the same map. Pure Python, deterministic, no clock of its own:
every observation carries its message's header stamp.

Decisions (the paper is silent on these):

- Pose: 'gps' (NavSatFix -> local ENU metres around the datum; the datum is the
  constructor's, else the first valid fix, so the entrance is at (0, 0, 0)), 'odometry'
  (nav_msgs/Odometry pose, metres in its frame) or 'pose' (geometry_msgs/PoseStamped).
  Messages of the other sources are ignored (an empty list, no rejection). A fix without
  altitude (NaN, which NavSatFix allows) is taken at the datum's altitude.
- Free space ('ir'): the latest reading of each IR sensor is kept; when every sensor has a
  reading newer than the last free-space observation and a pose is known, one WAYPOINT
  observation is emitted at the robot's position with confidence 1 - gamma, gamma = the
  mean Khepera-style reading (msg_defs.parsers.normalised_range). The check runs after
  every IR reading and every pose update; the stamp is that of the message that completed
  the set. ('pose'): each pose update emits a WAYPOINT with `default_free_confidence`
  (for bags with a pose source but no IR, such as the GPS-only bags); IR is then ignored.
- Victims: one VICTIM observation per detection point with the detector's confidence, at
  the robot's position ('robot', the paper) or at pose + Rz(yaw) (x, y, z) ('projected';
  the cloud is in the robot frame, z is added to the robot's height). Yaw comes from the
  pose source's orientation when it has one (odometry, pose), else from the latest IMU.
  An empty cloud gives no observation. Detections before any pose: Rejection('no_pose');
  projected without any yaw: Rejection('no_yaw').
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

from csom_mapper.core.checks import check_datum
from csom_mapper.core.errors import ObservationError
from csom_mapper.core.geodesy import Datum, EnuFrame
from csom_mapper.core.observation import NodeClass, Observation
from msg_defs import parsers
from msg_defs.contract import ir_key
from msg_defs.parsers import Rejection, RejectionCounter

__all__ = ['FREE_SPACE_SOURCES', 'POSE_SOURCES', 'VICTIM_MODES', 'ObservationAssembler']

POSE_SOURCES: Final = ('gps', 'odometry', 'pose')
VICTIM_MODES: Final = ('robot', 'projected')
FREE_SPACE_SOURCES: Final = ('ir', 'pose')

Result = list[Observation] | Rejection


class ObservationAssembler:
    """Messages in, observations out; see the module docstring for every rule.

    Keyword-only options: `pose_source` ('gps' | 'odometry' | 'pose'), `victim_mode`
    ('robot' | 'projected'), `ir_count` (an int n for keys 'front_0'..'front_{n-1}', or a
    list of keys such as ['ps0', 'ps1']), `datum` (None = first valid fix, or (lat0, lon0,
    alt0)), `free_space_from` ('ir' | 'pose'), `default_free_confidence` (in [0, 1], for
    'pose'), `clamp_ranges` (take finite Range readings outside the limits as +/-inf instead
    of rejecting them; for robots that do not follow REP 117).
    """

    def __init__(
        self,
        *,
        pose_source: str = 'gps',
        victim_mode: str = 'robot',
        ir_count: int | Sequence[str] = 4,
        datum: Sequence[float] | None = None,
        free_space_from: str = 'ir',
        default_free_confidence: float = 1.0,
        clamp_ranges: bool = False,
    ) -> None:
        if pose_source not in POSE_SOURCES:
            raise ValueError(f'pose_source must be one of {POSE_SOURCES}, got {pose_source!r}')
        if victim_mode not in VICTIM_MODES:
            raise ValueError(f'victim_mode must be one of {VICTIM_MODES}, got {victim_mode!r}')
        if free_space_from not in FREE_SPACE_SOURCES:
            raise ValueError(
                f'free_space_from must be one of {FREE_SPACE_SOURCES}, got {free_space_from!r}'
            )
        if not 0.0 <= float(default_free_confidence) <= 1.0:
            raise ValueError(
                f'default_free_confidence must be in [0, 1], got {default_free_confidence}'
            )
        if isinstance(ir_count, int):
            if ir_count < 1:
                raise ValueError(f'ir_count must be >= 1, got {ir_count}')
            keys = tuple(ir_key(i) for i in range(ir_count))
        else:
            keys = tuple(str(k) for k in ir_count)
            if not keys or len(set(keys)) != len(keys):
                raise ValueError(f'IR keys must be a non-empty list of distinct names: {keys}')
        self.pose_source = pose_source
        self.victim_mode = victim_mode
        self.free_space_from = free_space_from
        self.default_free_confidence = float(default_free_confidence)
        self.clamp_ranges = bool(clamp_ranges)
        self.ir_keys: tuple[str, ...] = keys
        self.rejections = RejectionCounter()
        self.emitted: dict[NodeClass, int] = {NodeClass.WAYPOINT: 0, NodeClass.VICTIM: 0}
        self.clamped_ranges = 0
        self._frame: EnuFrame | None = None
        checked = check_datum(datum)
        if checked is not None:
            self._frame = EnuFrame(*checked)
        self.position: tuple[float, float, float] | None = None
        self._pose_yaw: float | None = None
        self._imu_yaw: float | None = None
        self._gamma: dict[str, float] = {}
        self._fresh: set[str] = set()

    def __repr__(self) -> str:
        return (
            f'ObservationAssembler(pose_source={self.pose_source!r}, '
            f'victim_mode={self.victim_mode!r}, ir_count={list(self.ir_keys)!r}, '
            f'datum={self.datum!r}, free_space_from={self.free_space_from!r}, '
            f'default_free_confidence={self.default_free_confidence!r}, '
            f'clamp_ranges={self.clamp_ranges!r})'
        )

    # -- state -----------------------------------------------------------------------------

    @property
    def datum(self) -> Datum | None:
        """The ENU origin (lat0, lon0, alt0): the constructor's, or the first valid fix."""
        return None if self._frame is None else self._frame.datum

    @property
    def yaw(self) -> float | None:
        """The robot's yaw (rad): from the pose source when it has one, else the IMU's."""
        return self._pose_yaw if self._pose_yaw is not None else self._imu_yaw

    def _reject(self, rejection: Rejection) -> Rejection:
        self.rejections.add(rejection)
        return rejection

    def _observation(
        self, kind: NodeClass, position: tuple[float, float, float], conf: float, stamp: float
    ) -> Observation | Rejection:
        try:
            obs = Observation(kind, position, conf, stamp)
        except ObservationError as exc:
            return self._reject(Rejection('observation_invalid', str(exc)))
        self.emitted[kind] += 1
        return obs

    def _after_pose(self, stamp: float) -> Result:
        if self.free_space_from == 'pose':
            assert self.position is not None
            obs = self._observation(
                NodeClass.WAYPOINT, self.position, self.default_free_confidence, stamp
            )
            return obs if isinstance(obs, Rejection) else [obs]
        return self._try_free_space(stamp)

    def _try_free_space(self, stamp: float) -> Result:
        if self.position is None or len(self._fresh) < len(self.ir_keys):
            return []
        gamma = sum(self._gamma[k] for k in self.ir_keys) / len(self.ir_keys)
        self._fresh.clear()
        obs = self._observation(NodeClass.WAYPOINT, self.position, 1.0 - gamma, stamp)
        return obs if isinstance(obs, Rejection) else [obs]

    # -- pose sources ----------------------------------------------------------------------

    def on_navsatfix(self, msg: Any) -> Result:
        """sensor_msgs/NavSatFix: the pose when pose_source='gps' (ignored otherwise)."""
        if self.pose_source != 'gps':
            return []
        fix = parsers.parse_navsatfix(msg)
        if isinstance(fix, Rejection):
            return self._reject(fix)
        if self._frame is None:
            alt0 = fix.altitude if math.isfinite(fix.altitude) else 0.0
            self._frame = EnuFrame(fix.latitude, fix.longitude, alt0)
        alt = fix.altitude if math.isfinite(fix.altitude) else self._frame.datum.alt
        self.position = self._frame.to_enu(fix.latitude, fix.longitude, alt)
        return self._after_pose(fix.stamp)

    def _on_pose_reading(self, reading: parsers.PoseReading | Rejection) -> Result:
        if isinstance(reading, Rejection):
            return self._reject(reading)
        self.position = (reading.x, reading.y, reading.z)
        self._pose_yaw = reading.yaw
        return self._after_pose(reading.stamp)

    def on_odometry(self, msg: Any) -> Result:
        """nav_msgs/Odometry: the pose and yaw when pose_source='odometry' (else ignored)."""
        if self.pose_source != 'odometry':
            return []
        return self._on_pose_reading(parsers.parse_odometry(msg))

    def on_pose(self, msg: Any) -> Result:
        """geometry_msgs/PoseStamped: the pose and yaw when pose_source='pose' (else ignored)."""
        if self.pose_source != 'pose':
            return []
        return self._on_pose_reading(parsers.parse_pose_stamped(msg))

    def on_imu(self, msg: Any) -> Result:
        """sensor_msgs/Imu: remembers the yaw (used when the pose source has none)."""
        reading = parsers.parse_imu(msg)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        self._imu_yaw = reading.yaw
        return []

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
        if self.free_space_from != 'ir':
            return []
        reading = parsers.parse_range(msg, clamp=self.clamp_ranges)
        if isinstance(reading, Rejection):
            return self._reject(reading)
        if reading.clamped:
            self.clamped_ranges += 1
        self._gamma[key] = reading.gamma
        self._fresh.add(key)
        return self._try_free_space(reading.stamp)

    def on_detections(self, msg: Any) -> Result:
        """sensor_msgs/PointCloud2 of detections: one VICTIM observation per point."""
        cloud = parsers.parse_detections(msg)
        if isinstance(cloud, Rejection):
            return self._reject(cloud)
        if not cloud.points:
            return []
        if self.position is None:
            return self._reject(
                Rejection('no_pose', f'{len(cloud.points)} detections before any pose')
            )
        px, py, pz = self.position
        if self.victim_mode == 'robot':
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
        out: list[Observation] = []
        for d, pos in zip(cloud.points, positions, strict=True):
            obs = self._observation(NodeClass.VICTIM, pos, d.confidence, cloud.stamp)
            if isinstance(obs, Rejection):
                return obs
            out.append(obs)
        return out
