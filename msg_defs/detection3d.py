"""vision_msgs/Detection3DArray on `victim/detections`: the ecosystem's 3D detection message,
read as the detection cloud it stands for, and built from the cloud's values.

What the mapper takes from each Detection3D (the frame is the array's header frame):

- only its hypotheses whose `class_id` is the person class (`person_class`, default
  'person') count; of those, the highest score (the first of equal ones). A detection with
  none is another object and is left out; one with no hypothesis at all is bad input;
- the confidence is that hypothesis' score (in [0, 1]);
- the person's point is that hypothesis' pose position (ObjectHypothesisWithPose: the pose of
  the object's reference point under that class). Not the box centre: a detector's point is
  where it puts the person (the sim's: the blob's centre at its median depth), and a box
  centred on it could not reach every top the detector measures (the sim's highest point
  lies below its blob's centre in 2 of 334 detections counted over three worlds);
- the size (msg_defs.person) from the box (`bbox`, its centre, orientation and full size):
  `span` is its horizontal extent across the camera's ray (the horizontal line from the
  camera mount to the box centre, in base_link), `top` its highest corner's z in base_link.
  Both are rounded to float32, the precision the cloud form carries them in, so that the two
  forms of one detection give the person model the same numbers.

Frames: base_link, camera_link (REP 103 body frame at the camera mount) or
camera_optical_frame (z forward, x right, y down; contract.CAMERA_OPTICAL_FRAME); a
detection's own header frame, when set, must be the array's. A frame may carry a TF prefix
('robot_2/base_link', a team robot's: sim_bridge.team), which is dropped, as the mapper has
no TF and takes each frame as its own robot's. An array with no person
detection is a camera frame that saw nobody (negative evidence), as an empty cloud.

Bad input is a counted rejection: 'detection_frame' (another frame) and 'detection_invalid'
(a non-finite number, a negative size, a zero quaternion, a detection with no hypothesis, a
box whose span or top float32 cannot hold);
'confidence_out_of_range' as for the cloud. The whole array is refused on one bad detection,
as a cloud on one bad point.

`build_detection3d_array` is the sim's: from the very float32 values of its cloud, each
detection is a box from the floor (or its top, if lower) to its top, as deep along the ray
as it is wide, turned to face the camera, and a person hypothesis at the point; read back,
it gives the cloud's x, y, z, confidence, span and top to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

import numpy as np

from msg_defs import contract
from msg_defs.builders import build_header, build_point, build_quaternion, build_vector3
from msg_defs.parsers import Detection, DetectionCloud, _guarded, _Reject, _stamp
from msg_defs.types import MessageTypes

__all__ = ['DEFAULT_PERSON_CLASS', 'DETECTION3D_FRAMES', 'box_extent',
           'build_detection3d_array', 'parse_detection3d_array']

DEFAULT_PERSON_CLASS: Final = 'person'
#: The header frames a Detection3DArray may be in.
DETECTION3D_FRAMES: Final = (contract.BASE_FRAME, contract.CAMERA_FRAME,
                             contract.CAMERA_OPTICAL_FRAME)
_VISION: Final = 'vision_msgs/msg/'
_FLOAT32_MAX: Final = float(np.finfo(np.float32).max)
Vec = tuple[float, float, float]


def _finite(what: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise _Reject('detection_invalid', f'{what} not finite: {values}')


def _rotation(q: Any, what: str) -> tuple[Vec, Vec, Vec]:
    """The rotation matrix's rows of a geometry_msgs/Quaternion (normalised)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    _finite(what, x, y, z, w)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        raise _Reject('detection_invalid', f'{what} is a zero quaternion')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)),
            (2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)),
            (2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)))


def _unprefixed(frame_id: str) -> str:
    """A frame id without its leading slash and TF prefix: 'robot_2/base_link' -> 'base_link'."""
    return frame_id.lstrip('/').rsplit('/', 1)[-1]


def _to_base(frame: str, v: Vec, mount: Vec, *, direction: bool = False) -> Vec:
    """A point (or, with `direction`, a direction) of `frame` in base_link. base_link's are
    returned as they are (no arithmetic: the sim's values pass to the bit)."""
    if frame == contract.BASE_FRAME:
        return v
    if frame == contract.CAMERA_OPTICAL_FRAME:  # x right, y down, z forward
        v = (v[2], -v[0], -v[1])
    if direction:
        return v
    return (mount[0] + v[0], mount[1] + v[1], mount[2] + v[2])


def box_extent(centre: Vec, axes: Sequence[Vec], size: Vec,
               mount: Vec) -> tuple[float, float]:
    """(span, top) of a box in base_link (centre, its three unit axes and full size along
    them): its horizontal extent across the ray from the camera mount to its centre, and its
    highest corner's z. Unrounded; a centre straight above the mount takes base_link's x as
    the ray."""
    rx, ry = centre[0] - mount[0], centre[1] - mount[1]
    length = math.hypot(rx, ry)
    nx, ny = (-ry / length, rx / length) if length > 0.0 else (0.0, 1.0)
    half = [0.5 * s for s in size]
    across = sum(abs(nx * a[0] + ny * a[1]) * h for a, h in zip(axes, half, strict=True))
    up = sum(abs(a[2]) * h for a, h in zip(axes, half, strict=True))
    return 2.0 * across, centre[2] + up


def _person(results: Sequence[Any], person_class: str, index: int) -> Any | None:
    """The person hypothesis of highest score (the first of equal ones), None if none."""
    if not results:
        raise _Reject('detection_invalid', f'detection {index} has no hypothesis')
    best = None
    for r in results:
        if str(r.hypothesis.class_id) != person_class:
            continue
        score = float(r.hypothesis.score)
        _finite(f'detection {index} score', score)
        if best is None or score > float(best.hypothesis.score):
            best = r
    return best


@_guarded
def parse_detection3d_array(msg: Any, person_class: str = DEFAULT_PERSON_CLASS,
                            camera_mount: Sequence[float] = contract.CAMERA_MOUNT
                            ) -> DetectionCloud:
    """vision_msgs/Detection3DArray -> DetectionCloud | Rejection: its person detections as
    the cloud form's Detection points, in base_link (module docstring)."""
    stamp, raw_frame = _stamp(msg)
    frame = _unprefixed(raw_frame)
    if frame not in DETECTION3D_FRAMES:
        raise _Reject('detection_frame', f'frame {raw_frame!r} is none of {DETECTION3D_FRAMES}')
    mount = (float(camera_mount[0]), float(camera_mount[1]), float(camera_mount[2]))
    points: list[Detection] = []
    for i, det in enumerate(msg.detections):
        own = _unprefixed(str(det.header.frame_id))
        if own and own != frame:
            raise _Reject('detection_frame', f'detection {i} in {own!r}, its array in {frame!r}')
        hypothesis = _person(det.results, person_class, i)
        box = det.bbox
        rows = _rotation(box.center.orientation, f'detection {i} box orientation')
        c = box.center.position
        centre = (float(c.x), float(c.y), float(c.z))
        size = (float(box.size.x), float(box.size.y), float(box.size.z))
        _finite(f'detection {i} box', *centre, *size)
        if min(size) < 0.0:
            raise _Reject('detection_invalid', f'detection {i} box size {size} is negative')
        if hypothesis is None:
            continue
        confidence = float(hypothesis.hypothesis.score)
        if not 0.0 <= confidence <= 1.0:
            raise _Reject('confidence_out_of_range', f'detection {i} score {confidence}')
        p = hypothesis.pose.pose.position
        point = (float(p.x), float(p.y), float(p.z))
        _finite(f'detection {i} pose', *point)
        axes = [_to_base(frame, (rows[0][k], rows[1][k], rows[2][k]), mount, direction=True)
                for k in range(3)]
        span, top = box_extent(_to_base(frame, centre, mount), axes, size, mount)
        if not (abs(span) <= _FLOAT32_MAX and abs(top) <= _FLOAT32_MAX):
            raise _Reject('detection_invalid', f'detection {i} box span {span}, top {top} '
                          'beyond float32')
        x, y, z = _to_base(frame, point, mount)
        points.append(Detection(x, y, z, confidence, float(np.float32(span)),
                                float(np.float32(top))))
    return DetectionCloud(tuple(points), stamp, frame)


def build_detection3d_array(T: MessageTypes, stamp_ns: int, frame_id: str,
                            points: Sequence[Sequence[float]], *,
                            person_class: str = DEFAULT_PERSON_CLASS,
                            camera_mount: Sequence[float] = contract.CAMERA_MOUNT) -> Any:
    """vision_msgs/Detection3DArray of (x, y, z, confidence, span, top) detections in
    base_link, each value first rounded to float32 as the cloud form packs it (module
    docstring); [] gives an empty array (looked and saw nobody)."""
    if _unprefixed(frame_id) != contract.BASE_FRAME:
        raise ValueError(f'the sim builds its detections in {contract.BASE_FRAME}, '
                         f'not {frame_id!r}')
    mx, my = float(camera_mount[0]), float(camera_mount[1])
    zero_cov = [0.0] * 36
    detections = []
    for i, p in enumerate(points):
        if len(p) != 6:
            raise ValueError(f'point {i} must be (x, y, z, confidence, span, top), got {p!r}')
        x, y, z, confidence, span, top = (float(np.float32(v)) for v in p)
        if not all(math.isfinite(v) for v in (x, y, z, confidence, span, top)) or span < 0.0:
            raise ValueError(f'point {i} must be finite with a span >= 0, got {p!r}')
        bottom = min(0.0, top)
        yaw = math.atan2(y - my, x - mx)
        centre = T.Pose(position=build_point(T, (x, y, 0.5 * (bottom + top))),
                        orientation=build_quaternion(
                            T, (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))))
        hypothesis = T.get(f'{_VISION}ObjectHypothesisWithPose')(
            hypothesis=T.get(f'{_VISION}ObjectHypothesis')(class_id=person_class,
                                                          score=confidence),
            pose=T.PoseWithCovariance(
                pose=T.Pose(position=build_point(T, (x, y, z)),
                            orientation=build_quaternion(T, (0.0, 0.0, 0.0, 1.0))),
                covariance=T.float64_array(zero_cov)))
        detections.append(T.get(f'{_VISION}Detection3D')(
            header=build_header(T, stamp_ns, frame_id), results=[hypothesis],
            bbox=T.get(f'{_VISION}BoundingBox3D')(
                center=centre, size=build_vector3(T, (span, span, top - bottom))),
            id=''))
    return T.get(f'{_VISION}Detection3DArray')(header=build_header(T, stamp_ns, frame_id),
                                               detections=detections)
