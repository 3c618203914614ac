"""The robot's TF (REP 105): map -> odom from the fused pose, odom -> base_link from the wheels,
and the sensors' fixed frames under base_link, as geometry_msgs/TransformStamped.

`/tf` carries what moves (`map_odom_transform` from the mapper, `odom_transform` from the
sim as a wheel-odometry driver publishes it), `/tf_static` the fixed frames, all in one
message (`static_transforms`, transient local as tf2's static broadcaster does). The frames
are those of msg_defs/contract.py and follow REP 103: `camera_link` is the camera's body
frame (x forward, with base_link's axes, at the camera mount) and its child
`camera_optical_frame` (z along the view, x right, y down), the frame CameraInfo names, is
turned from it by the optical rotation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

from msg_defs import contract
from msg_defs.builders import build_header, build_quaternion, build_vector3, yaw_to_quaternion
from msg_defs.types import MessageTypes

__all__ = ['OPTICAL_ROTATION', 'build_transform', 'compose_planar', 'map_odom_transform',
           'odom_transform', 'static_transforms']

#: A body frame (x forward) -> its optical frame looking along x: z forward, x right, y down
#: (x, y, z, w).
OPTICAL_ROTATION: Final = (-0.5, 0.5, -0.5, 0.5)


def build_transform(T: MessageTypes, stamp_ns: int, parent: str, child: str,
                    translation: Sequence[float],
                    rotation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> Any:
    """geometry_msgs/TransformStamped: the pose of `child` in `parent` (m; x, y, z, w)."""
    return T.TransformStamped(
        header=build_header(T, stamp_ns, parent), child_frame_id=str(child),
        transform=T.Transform(translation=build_vector3(T, translation),
                              rotation=build_quaternion(T, rotation)))


def map_odom_transform(T: MessageTypes, stamp_ns: int, x: float, y: float, yaw: float) -> Any:
    """map -> odom: where the fused pose puts the odometry frame (PoseFilter.map_from_odom)."""
    return build_transform(T, stamp_ns, contract.MAP_FRAME, contract.ODOM_FRAME, (x, y, 0.0),
                           yaw_to_quaternion(yaw))


def odom_transform(T: MessageTypes, stamp_ns: int, x: float, y: float, yaw: float) -> Any:
    """odom -> base_link: the wheel odometry's pose, as its driver broadcasts it."""
    return build_transform(T, stamp_ns, contract.ODOM_FRAME, contract.BASE_FRAME, (x, y, 0.0),
                           yaw_to_quaternion(yaw))


def static_transforms(T: MessageTypes, stamp_ns: int, *,
                      ir_angles: Sequence[float] = contract.IR_ANGLES,
                      ir_offset: float = contract.IR_OFFSET,
                      camera_mount: Sequence[float] = contract.CAMERA_MOUNT,
                      antenna_height: float = 0.0, prefix: str = '') -> list[Any]:
    """Every sensor frame under base_link: gps_link, imu_link, ir_front_<i>_link (at
    `ir_offset` along its angle, facing out), camera_link (at `camera_mount`, x forward) and
    below it camera_optical_frame (the optical rotation, same origin). `prefix` goes before
    every frame id (a team robot's, 'robot_2/': sim_bridge.team)."""
    base = prefix + contract.BASE_FRAME
    camera = prefix + contract.CAMERA_FRAME
    out = [build_transform(T, stamp_ns, base, prefix + contract.GPS_FRAME,
                           (0.0, 0.0, antenna_height)),
           build_transform(T, stamp_ns, base, prefix + contract.IMU_FRAME, (0.0, 0.0, 0.0))]
    for i, angle in enumerate(ir_angles):
        out.append(build_transform(
            T, stamp_ns, base, prefix + contract.ir_frame(i),
            (ir_offset * math.cos(angle), ir_offset * math.sin(angle), 0.0),
            yaw_to_quaternion(angle)))
    out.append(build_transform(T, stamp_ns, base, camera, camera_mount))
    out.append(build_transform(T, stamp_ns, camera, prefix + contract.CAMERA_OPTICAL_FRAME,
                               (0.0, 0.0, 0.0), OPTICAL_ROTATION))
    return out


def compose_planar(a: tuple[float, float, float],
                   b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The planar pose b (x, y, yaw) seen from a's frame, in a's parent: a * b."""
    ax, ay, ayaw = a
    c, s = math.cos(ayaw), math.sin(ayaw)
    yaw = math.atan2(math.sin(ayaw + b[2]), math.cos(ayaw + b[2]))
    return ax + c * b[0] - s * b[1], ay + s * b[0] + c * b[1], yaw
