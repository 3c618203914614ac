"""Message-class namespaces, so one builder makes rclpy messages and rosbags messages alike.

`RclpyTypes()` holds the generated rclpy classes (imported when it is made, not when this
module is); `RosbagsTypes(typestore)` holds the dataclasses of a rosbags type store. Both
expose the same attribute names (`T.NavSatFix`, `T.Header`, ...), `T.get('pkg/msg/Name')`,
and the array helpers the worlds disagree on: rosbags wants numpy arrays for every array
field, rclpy wants `array.array('B')` for a uint8 sequence and `array.array('d')` for a
variable-length float64 one, and takes numpy for fixed float64 arrays. Builders pass every
field by keyword, because the rosbags dataclasses have no defaults.

The names are the Jazzy definitions; a Humble store lacks `Range.variance` and the newer
Marker fields, so builders are for Jazzy stores (parsers accept both).
"""

from __future__ import annotations

import array
import importlib
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # rosbags is imported when a store is made, not with this module
    from rosbags.typesys.store import Typestore

__all__ = ['MESSAGE_NAMES', 'MessageTypes', 'RclpyTypes', 'RosbagsTypes', 'jazzy_typestore']

MESSAGE_NAMES: Final = {
    'Time': 'builtin_interfaces/msg/Time',
    'Duration': 'builtin_interfaces/msg/Duration',
    'Header': 'std_msgs/msg/Header',
    'ColorRGBA': 'std_msgs/msg/ColorRGBA',
    'Point': 'geometry_msgs/msg/Point',
    'Quaternion': 'geometry_msgs/msg/Quaternion',
    'Vector3': 'geometry_msgs/msg/Vector3',
    'Pose': 'geometry_msgs/msg/Pose',
    'PoseStamped': 'geometry_msgs/msg/PoseStamped',
    'PoseWithCovariance': 'geometry_msgs/msg/PoseWithCovariance',
    'PoseWithCovarianceStamped': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'Transform': 'geometry_msgs/msg/Transform',
    'TransformStamped': 'geometry_msgs/msg/TransformStamped',
    'Twist': 'geometry_msgs/msg/Twist',
    'TwistWithCovariance': 'geometry_msgs/msg/TwistWithCovariance',
    'Odometry': 'nav_msgs/msg/Odometry',
    'NavSatFix': 'sensor_msgs/msg/NavSatFix',
    'NavSatStatus': 'sensor_msgs/msg/NavSatStatus',
    'Range': 'sensor_msgs/msg/Range',
    'Imu': 'sensor_msgs/msg/Imu',
    'PointCloud2': 'sensor_msgs/msg/PointCloud2',
    'PointField': 'sensor_msgs/msg/PointField',
    'CameraInfo': 'sensor_msgs/msg/CameraInfo',
    'RegionOfInterest': 'sensor_msgs/msg/RegionOfInterest',
    'CompressedImage': 'sensor_msgs/msg/CompressedImage',
    'Clock': 'rosgraph_msgs/msg/Clock',
    'Marker': 'visualization_msgs/msg/Marker',
    'MarkerArray': 'visualization_msgs/msg/MarkerArray',
    'MeshFile': 'visualization_msgs/msg/MeshFile',
    'UVCoordinate': 'visualization_msgs/msg/UVCoordinate',
}
"""Attribute name -> 'pkg/msg/Name' of every class a namespace exposes."""


class MessageTypes:
    """The common shape of both namespaces; attributes are the names of MESSAGE_NAMES.

    `world` is 'rclpy' or 'rosbags'. Attributes are typed `Any`: the two worlds' classes
    share field names, not a Python type.
    """

    world: str = ''
    Time: Any
    Duration: Any
    Header: Any
    ColorRGBA: Any
    Point: Any
    Quaternion: Any
    Vector3: Any
    Pose: Any
    PoseStamped: Any
    PoseWithCovariance: Any
    Transform: Any
    TransformStamped: Any
    PoseWithCovarianceStamped: Any
    Twist: Any
    TwistWithCovariance: Any
    Odometry: Any
    NavSatFix: Any
    NavSatStatus: Any
    Range: Any
    Imu: Any
    PointCloud2: Any
    PointField: Any
    CameraInfo: Any
    RegionOfInterest: Any
    CompressedImage: Any
    Clock: Any
    Marker: Any
    MarkerArray: Any
    MeshFile: Any
    UVCoordinate: Any

    def __init__(self) -> None:
        self._by_type: dict[str, Any] = {}
        for attr, msgtype in MESSAGE_NAMES.items():
            cls = self._load(msgtype)
            setattr(self, attr, cls)
            self._by_type[msgtype] = cls

    def _load(self, msgtype: str) -> Any:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f'{type(self).__name__}()'

    def get(self, msgtype: str) -> Any:
        """The class of a 'pkg/msg/Name' type (any type the world knows, not only ours)."""
        cls = self._by_type.get(msgtype)
        if cls is None:
            cls = self._load(msgtype)
            self._by_type[msgtype] = cls
        return cls

    def float64_array(self, values: Iterable[float]) -> npt.NDArray[np.float64]:
        """A fixed-size float64 array field (covariances): numpy in both worlds."""
        return np.array(list(values), dtype=np.float64)

    def uint8_array(self, data: bytes) -> array.array[int] | npt.NDArray[np.uint8]:
        """A uint8 sequence field (PointCloud2.data, ...)."""
        raise NotImplementedError

    def float64_sequence(self, values: Iterable[float]) -> array.array[float] | npt.NDArray[
            np.float64]:
        """A variable-length float64 field (CameraInfo.d): numpy here, as rosbags wants."""
        return np.array(list(values), dtype=np.float64)


class RclpyTypes(MessageTypes):
    """The rclpy message classes (their packages are imported when this is made)."""

    world = 'rclpy'

    def _load(self, msgtype: str) -> Any:
        package, kind, name = _split(msgtype)
        try:
            module = importlib.import_module(f'{package}.{kind}')
            return getattr(module, name)
        except (ImportError, AttributeError):
            raise KeyError(f'rclpy has no message type {msgtype!r}') from None

    def uint8_array(self, data: bytes) -> array.array[int]:
        """array.array('B'): rclpy stores uint8 sequences so and accepts it without a check."""
        return array.array('B', bytes(data))

    def float64_sequence(self, values: Iterable[float]) -> array.array[float]:
        """array.array('d'): rclpy refuses numpy arrays for variable-length float64 fields."""
        return array.array('d', [float(v) for v in values])


class RosbagsTypes(MessageTypes):
    """The dataclasses of a rosbags type store (`get_typestore(Stores.ROS2_JAZZY)`)."""

    world = 'rosbags'

    def __init__(self, typestore: Typestore) -> None:
        self.typestore = typestore
        super().__init__()

    def __repr__(self) -> str:
        return f'RosbagsTypes({self.typestore!r})'

    def _load(self, msgtype: str) -> Any:
        try:
            return self.typestore.types[msgtype]
        except KeyError:
            raise KeyError(f'the rosbags type store has no message type {msgtype!r}') from None

    def uint8_array(self, data: bytes) -> npt.NDArray[np.uint8]:
        """A numpy uint8 array, as rosbags (de)serializes them."""
        return np.frombuffer(bytes(data), dtype=np.uint8).copy()


def jazzy_typestore() -> Typestore:
    """The rosbags type store of ROS 2 Jazzy (what this project writes), with our interface
    packages' messages registered (msg_defs.interface_defs)."""
    # rosbags is not in package.xml: on a ROS install the nodes (RclpyTypes) run without it
    from rosbags.typesys import Stores, get_typestore

    from msg_defs.interface_defs import register_interfaces  # it imports rosbags, as here

    return register_interfaces(get_typestore(Stores.ROS2_JAZZY))


def _split(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise KeyError(f"message type must look like 'pkg/msg/Name', got {msgtype!r}")
    return parts[0], parts[1], parts[2]
