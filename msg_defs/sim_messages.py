"""The simulation's outputs as contract messages: one function for sim_node and `csom simulate`.

Both the live sim node (rclpy messages) and the headless bag writer (rosbags messages) call
`SimMessages.frame_messages`, so a bag and a live run carry the same messages, field for field.
Reads sim_bridge's plain records by attribute (duck-typed), imports nothing from it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from csom_mapper.core.geodesy import EnuFrame
from msg_defs import builders, contract, markers
from msg_defs.detection3d import build_detection3d_array
from msg_defs.types import MessageTypes

# The datum of the simulated world's entrance when none is given: a documented, fixed
# place (the EPFL campus, Lausanne), so GPS messages of a seed are the same everywhere.
DEFAULT_DATUM: tuple[float, float, float] = (46.5191, 6.5668, 400.0)


@dataclass(frozen=True, slots=True)
class TopicMessage:
    """A message for a contract topic (relative name) at a sim time (ns)."""

    topic: str
    stamp_ns: int
    msg: Any


def _box_quaternion(yaw: float, tilt: float) -> tuple[float, float, float, float]:
    """Rz(yaw) * Rx(tilt) as (x, y, z, w): the orientation sim_bridge gives its boxes."""
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    cr, sr = math.cos(tilt / 2.0), math.sin(tilt / 2.0)
    return (cy * sr, sy * sr, sy * cr, cy * cr)


class SimMessages:
    """Builds the contract messages of sim frames with a message-type namespace `T`.

    `camera` is the sim's camera config (anything with `width`, `height` and `hfov_deg`:
    sim_bridge.sensors.CameraConfig); with it every camera frame also gets its
    `camera/camera_info`, without it (a test of other topics) none is built. `detections`
    is the form of `victim/detections` (contract.DETECTION_FORMS): 'pointcloud' or
    'detection3d', the latter filled from the cloud's float32 values (msg_defs/detection3d.py).
    `frame_prefix` goes before every frame id a robot's messages name ('robot_2/' gives
    'robot_2/base_link'): a team's robots share one TF tree (sim_bridge.team); '' for one.
    """

    def __init__(self, T: MessageTypes, *, datum: tuple[float, float, float] = DEFAULT_DATUM,
                 clock_every: int = 1, camera: Any = None,
                 detections: str = 'pointcloud', frame_prefix: str = '') -> None:
        if clock_every < 1:
            raise ValueError(f'clock_every must be >= 1 step, got {clock_every}')
        if detections not in contract.DETECTION_FORMS:
            raise ValueError(f'detections must be one of {tuple(contract.DETECTION_FORMS)}, '
                             f'got {detections!r}')
        self.detections = detections
        self.prefix = frame_prefix
        f = self.frame
        self._frames = (f(contract.GPS_FRAME), f(contract.ODOM_FRAME), f(contract.BASE_FRAME),
                        f(contract.IMU_FRAME), f(contract.CAMERA_OPTICAL_FRAME))
        self.T = T
        self.enu = EnuFrame(*datum)
        self.clock_every = clock_every
        self.camera = None if camera is None else (
            int(camera.width), int(camera.height), math.radians(float(camera.hfov_deg)))

    def frame(self, name: str) -> str:
        """A frame id of this robot's: `name` behind the frame prefix."""
        return self.prefix + name

    def camera_info(self, stamp_ns: int) -> TopicMessage | None:
        """camera/camera_info at `stamp_ns` (None without a camera config)."""
        if self.camera is None:
            return None
        width, height, hfov = self.camera
        return TopicMessage(contract.CAMERA_INFO.name, stamp_ns, builders.build_camera_info(
            self.T, stamp_ns, self._frames[4], width, height, hfov))

    def frame_messages(self, frame: Any) -> list[TopicMessage]:
        """Every message due at this frame, in a fixed order: clock, GPS, odometry, IMU, the
        magnetometer's heading, IR, camera info, detections. A GPS reading in a dropout
        (`valid` False) is sent with status NO_FIX; the camera info of a camera frame has its
        detections' stamp."""
        T, stamp = self.T, int(frame.stamp_ns)
        gps_frame, odom_frame, base_frame, imu_frame, _ = self._frames
        out: list[TopicMessage] = []
        if frame.step % self.clock_every == 0:
            out.append(TopicMessage(contract.CLOCK.name, stamp, builders.build_clock(T, stamp)))
        if frame.gps is not None:
            lat, lon, alt = self.enu.to_geodetic(*frame.gps.enu)
            out.append(TopicMessage(contract.GPS_FIX.name, stamp, builders.build_navsatfix(
                T, stamp, gps_frame, lat, lon, alt, frame.gps.covariance_diag,
                status_ok=bool(getattr(frame.gps, 'valid', True)))))
        odom = getattr(frame, 'odom', None)
        if odom is not None:
            out.append(TopicMessage(contract.ODOMETRY.name, stamp, builders.build_odometry(
                T, stamp, odom_frame, base_frame, odom.x, odom.y, odom.yaw,
                odom.pose_covariance, odom.linear, odom.angular, odom.twist_covariance)))
        if frame.imu is not None:
            imu = frame.imu
            out.append(TopicMessage(contract.IMU.name, stamp, builders.build_imu(
                T, stamp, imu_frame, imu.orientation, imu.yaw_variance,
                angular_velocity=(0.0, 0.0, imu.angular_velocity_z),
                angular_velocity_var=float(getattr(imu, 'angular_velocity_variance', 0.0)))))
        heading = getattr(frame, 'heading', None)
        if heading is not None:
            out.append(TopicMessage(contract.HEADING.name, stamp, builders.build_imu(
                T, stamp, imu_frame, heading.orientation, heading.variance)))
        if frame.ir is not None:
            for i, reading in enumerate(frame.ir):
                out.append(TopicMessage(contract.ir_topic(i), stamp, builders.build_range(
                    T, stamp, self.frame(contract.ir_frame(i)), reading.range_m, reading.min_range,
                    reading.max_range, reading.fov)))
        if frame.detections is not None:
            info = self.camera_info(stamp)
            if info is not None:
                out.append(info)
            points = [(d.x, d.y, d.z, d.confidence, d.span, d.top) for d in frame.detections]
            if self.detections == 'detection3d':
                msg = build_detection3d_array(T, stamp, base_frame, points)
            else:
                msg = builders.build_detections(T, stamp, base_frame, points)
            out.append(TopicMessage(contract.DETECTIONS.name, stamp, msg))
        return out

    def ground_truth(self, world: Any, stamp_ns: int = 0) -> TopicMessage:
        """sim/ground_truth: walls and rubble as boxes, victims as cylinders, decoys as boxes
        or cylinders in their own namespace, the entrance."""
        obstacles = [_marker_box(b) for b in _boxes(world)]
        victims = [markers.VictimShape((v.x, v.y, v.height / 2.0), v.radius, v.height)
                   for v in world.victims]
        decoys = [markers.VictimShape(tuple(d.center), d.radius, d.height)
                  if d.shape == 'cylinder' else _marker_box(d)
                  for d in getattr(world, 'decoys', ())]
        entrance = (float(world.entrance[0]), float(world.entrance[1]), 0.0)
        msg = markers.build_ground_truth_markers(self.T, stamp_ns, obstacles, victims, entrance,
                                                 decoys=decoys)
        return TopicMessage(contract.GROUND_TRUTH.name, stamp_ns, msg)


def _marker_box(b: Any) -> markers.Box:
    """A box of sim_bridge (centre, half extents, yaw, tilt) as the marker builder's Box."""
    return markers.Box(tuple(b.center), tuple(2.0 * h for h in b.half_extents), float(b.yaw),
                       _box_quaternion(float(b.yaw), float(b.tilt)))


def _boxes(world: Any) -> Iterable[Any]:
    yield from world.walls
    yield from world.rubble
