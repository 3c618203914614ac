"""The robot's senses: four front IR rays, GPS (local ENU + covariance, optionally with the
faults of sim_bridge.gps_faults), IMU (yaw, optionally with the gyro drift of
sim_bridge.imu_faults), and a camera whose victim detector sees only
the RGB image and the depth buffer. Wheel odometry is in sim_bridge.odometry.

Each sensor takes the true pose and a numpy Generator; the same generator state gives the
same reading. Readings are small immutable values; the ROS messages are built from them
elsewhere (msg_defs), and latitude/longitude from the ENU position by the bag layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal, NamedTuple

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from sim_bridge.errors import SimConfigError
from sim_bridge.gps_faults import GpsFaults, check_fault_fields, faults_enabled
from sim_bridge.imu_faults import GyroDrift, check_imu_fault_fields, imu_faults_enabled
from sim_bridge.physics import PhysicsWorld, hfov_to_vfov
from sim_bridge.robot import Pose2D

NoiseModel = Literal['uniform', 'gaussian']
NOISE_MODELS: Final = ('uniform', 'gaussian')
#: 4-connected blobs, as in the detector's definition of "one person".
FOUR_CONNECTED: Final = ndimage.generate_binary_structure(2, 1)


def _noise(rng: np.random.Generator, model: str, scale: float, size: int) -> np.ndarray:
    """Zero-mean noise: uniform in [-scale, scale] or Gaussian with sigma = scale."""
    if model == 'uniform':
        return rng.uniform(-scale, scale, size) if scale > 0 else np.zeros(size)
    return rng.normal(0.0, scale, size) if scale > 0 else np.zeros(size)


def noise_variance(model: str, scale: float) -> float:
    """Variance of `_noise`: a^2/3 for uniform +-a, sigma^2 for Gaussian."""
    return scale * scale / 3.0 if model == 'uniform' else scale * scale


def _check_model(model: str, what: str) -> None:
    if model not in NOISE_MODELS:
        raise SimConfigError(f'{what} noise model must be one of {NOISE_MODELS}, got {model!r}')


# --------------------------------------------------------------------------- IR


class IrReading(NamedTuple):
    """One IR sensor: range (m, REP 117: +inf nothing in range, -inf closer than min_range),
    Khepera-style value in [0, 1] (0 nothing in range, 1 very close), and its geometry
    (min/max range m, field of view rad, mounting angle rad, left positive)."""

    range_m: float
    value: float
    min_range: float
    max_range: float
    fov: float
    angle: float


@dataclass(frozen=True, slots=True)
class IrConfig:
    """Four front IR sensors: angles (deg, left positive), range limits (m), cone (rad),
    ray height (m) and uniform range noise amplitude (m, the paper's noise model)."""

    angles_deg: tuple[float, ...] = (45.0, 15.0, -15.0, -45.0)
    min_range: float = 0.02
    max_range: float = 0.4
    fov: float = 0.3
    height: float = 0.03
    noise: float = 0.005

    def __post_init__(self) -> None:
        if not (0 <= self.min_range < self.max_range):
            raise SimConfigError('IR ranges must satisfy 0 <= min_range < max_range')
        if self.noise < 0:
            raise SimConfigError('IR noise must be >= 0')


def ir_value(range_m: float, min_range: float, max_range: float) -> float:
    """Khepera-style value: 1 at or below min_range, falling linearly to 0 at max_range."""
    if range_m == math.inf:
        return 0.0
    if range_m == -math.inf:
        return 1.0
    return min(1.0, max(0.0, 1.0 - (range_m - min_range) / (max_range - min_range)))


class IrArray:
    """rayTestBatch from the robot's centre; range is measured from the body's surface."""

    def __init__(self, physics: PhysicsWorld, config: IrConfig, robot_radius: float) -> None:
        self.physics = physics
        self.config = config
        self.radius = robot_radius
        self._angles = np.radians(np.asarray(config.angles_deg, dtype=float))

    def read(self, pose: Pose2D, rng: np.random.Generator) -> list[IrReading]:
        """One reading per sensor, in the order of `angles_deg`."""
        c = self.config
        n = len(self._angles)
        length = self.radius + c.max_range + c.noise
        heading = pose.yaw + self._angles
        dx, dy = np.cos(heading), np.sin(heading)
        starts = [[pose.x, pose.y, c.height]] * n
        ends = [[pose.x + length * float(ax), pose.y + length * float(ay), c.height]
                for ax, ay in zip(dx, dy, strict=True)]
        hits = self.physics.cast_rays(starts, ends)
        noise = _noise(rng, 'uniform', c.noise, n)
        out = []
        for k, (uid, frac) in enumerate(hits):
            if uid < 0:
                r = math.inf
            else:
                r = frac * length - self.radius + float(noise[k])
                if r > c.max_range:
                    r = math.inf
                elif r < c.min_range:
                    r = -math.inf
            out.append(IrReading(r, ir_value(r, c.min_range, c.max_range), c.min_range,
                                 c.max_range, c.fov, float(self._angles[k])))
        return out


# --------------------------------------------------------------------------- GPS


class GpsReading(NamedTuple):
    """Noisy position in local ENU metres around the datum (the entrance), with the
    per-axis variance that matches the noise (the NavSatFix covariance diagonal: white
    noise plus the fault bias's stationary variance); `valid` False in a dropout (NO_FIX)."""

    enu: tuple[float, float, float]
    covariance_diag: tuple[float, float, float]
    model: str
    valid: bool = True


@dataclass(frozen=True, slots=True)
class GpsConfig:
    """GPS noise: `model` uniform (the paper; +-scale) or gaussian (sigma = scale), with
    separate horizontal and vertical scales (m); `antenna_height` is the true up value.

    Faults (sim_bridge.gps_faults; all off by default, presets in GPS_FAULT_PRESETS): a
    Gauss-Markov bias per axis with stationary sigma `bias_sigma` (m) and time constant
    `bias_tau` (s); outlier jumps of `outlier_magnitude` m at `outlier_rate` per second held
    `outlier_duration` s (0 = one fix); NO_FIX dropouts at `dropout_rate` per second lasting
    `dropout_duration` s.
    """

    model: NoiseModel = 'uniform'
    horizontal: float = 0.1
    vertical: float = 0.1
    antenna_height: float = 0.0
    bias_sigma: float = 0.0
    bias_tau: float = 30.0
    outlier_rate: float = 0.0
    outlier_magnitude: float = 5.0
    outlier_duration: float = 0.0
    dropout_rate: float = 0.0
    dropout_duration: float = 3.0

    def __post_init__(self) -> None:
        _check_model(self.model, 'GPS')
        if self.horizontal < 0 or self.vertical < 0:
            raise SimConfigError('GPS noise scales must be >= 0')
        check_fault_fields(self)


class Gps:
    """True position plus independent per-axis white noise, plus the faults when any is on.

    The white noise is drawn from the `rng` of `read` exactly as without faults; the faults
    use the generator given here (`fault_rng`, its own stream), advanced once per fix of
    period `period_s` (s).
    """

    def __init__(self, config: GpsConfig, *, period_s: float = 0.2,
                 fault_rng: np.random.Generator | None = None) -> None:
        self.config = config
        self.faults: GpsFaults | None = None
        bias_var = 0.0
        if faults_enabled(config):
            if fault_rng is None:
                raise SimConfigError('GPS faults need a fault_rng')
            self.faults = GpsFaults(config, period_s, fault_rng)
            bias_var = self.faults.bias_variance
        h = noise_variance(config.model, config.horizontal) + bias_var
        v = noise_variance(config.model, config.vertical) + bias_var
        self.covariance_diag = (h, h, v)

    def read(self, pose: Pose2D, rng: np.random.Generator) -> GpsReading:
        """One fix: ENU position with noise (and faults)."""
        c = self.config
        nh = _noise(rng, c.model, c.horizontal, 2)
        nv = _noise(rng, c.model, c.vertical, 1)
        enu = (pose.x + float(nh[0]), pose.y + float(nh[1]), c.antenna_height + float(nv[0]))
        if self.faults is None:
            return GpsReading(enu, self.covariance_diag, c.model)
        fault = self.faults.sample()
        ox, oy, oz = fault.offset
        return GpsReading((enu[0] + ox, enu[1] + oy, enu[2] + oz), self.covariance_diag,
                          c.model, fault.valid)


# --------------------------------------------------------------------------- IMU


class ImuReading(NamedTuple):
    """Orientation quaternion (x, y, z, w) from a noisy yaw, the yaw itself (rad), its
    variance, and the angular velocity about z (rad/s; noise-free, variance 0, unless the
    gyro's faults are on)."""

    orientation: tuple[float, float, float, float]
    yaw: float
    yaw_variance: float
    angular_velocity_z: float
    angular_velocity_variance: float = 0.0


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """Yaw noise: gaussian (sigma = yaw_noise, rad) or uniform (+-yaw_noise).

    Faults (sim_bridge.imu_faults; all off by default, presets in IMU_FAULT_PRESETS): the
    yaw of an integrated gyro with a turn-on bias of sigma `gyro_bias_sigma` (rad/s), a bias
    random walk `gyro_bias_walk` (rad/s per sqrt(s)), an angle random walk `gyro_arw`
    (rad per sqrt(s)) and a scale factor error of sigma `gyro_scale_sigma` (a fraction).
    """

    model: NoiseModel = 'gaussian'
    yaw_noise: float = 0.01
    gyro_bias_sigma: float = 0.0
    gyro_bias_walk: float = 0.0
    gyro_arw: float = 0.0
    gyro_scale_sigma: float = 0.0

    def __post_init__(self) -> None:
        _check_model(self.model, 'IMU')
        if self.yaw_noise < 0:
            raise SimConfigError('IMU yaw_noise must be >= 0')
        check_imu_fault_fields(self)


class Imu:
    """Planar orientation sensor (roll = pitch = 0 on the flat floor).

    The white yaw noise is drawn from the `rng` of `read` exactly as without faults; the
    gyro's drift, when on, uses the generator given here (`fault_rng`, its own stream),
    advanced once per sample of period `period_s` (s), and adds to that noise.
    """

    def __init__(self, config: ImuConfig, *, period_s: float = 0.05,
                 fault_rng: np.random.Generator | None = None) -> None:
        self.config = config
        self.yaw_variance = noise_variance(config.model, config.yaw_noise)
        self.drift: GyroDrift | None = None
        if imu_faults_enabled(config):
            if fault_rng is None:
                raise SimConfigError('IMU faults need a fault_rng')
            self.drift = GyroDrift(config, period_s, fault_rng)

    def read(self, pose: Pose2D, angular_z: float, rng: np.random.Generator) -> ImuReading:
        """One sample of orientation (noisy yaw) and yaw rate."""
        yaw = pose.yaw + float(_noise(rng, self.config.model, self.config.yaw_noise, 1)[0])
        if self.drift is None:
            yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            return ImuReading(q, yaw, self.yaw_variance, float(angular_z))
        gyro = self.drift.sample(pose.yaw, float(angular_z))
        yaw = (yaw + gyro.yaw_error + math.pi) % (2 * math.pi) - math.pi
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        return ImuReading(q, yaw, self.yaw_variance + gyro.yaw_variance, gyro.rate,
                          gyro.rate_variance)


# --------------------------------------------------------------------------- camera


class Detection(NamedTuple):
    """One detected person: a point (m) in the robot frame (base_link, REP 103: x forward,
    y left, z up), the detector's confidence in [0, 1], and the noisy bearing (rad, left
    positive) and range (m, horizontal, from the camera) it came from; `pixels` is the
    blob's size. `span` and `top` are the blob's measured extent (`blob_extent`): its
    horizontal width across the line of sight (m) and its highest point above the floor
    (m, base_link z), what the mapper's person gate reads."""

    x: float
    y: float
    z: float
    confidence: float
    bearing: float
    range: float
    pixels: int
    span: float = 0.0
    top: float = 0.0


@dataclass(frozen=True, slots=True)
class CameraConfig:
    """Front camera and victim detector.

    Image: width x height pixels, horizontal field of view (deg), clip planes (m), mounted
    `mount_height` m up and `mount_forward` m ahead of the robot centre (None: just outside
    the body). Detector: a pixel is victim-coloured when it is neutral grey (channel spread
    <= grey_tolerance) with brightness in [grey_min, grey_max] (the TinyRenderer's empty
    background is pure white, so it is excluded); each 4-connected blob of at least
    `min_blob_pixels` is one person. Its confidence is min(1, blob pixels / image pixels /
    full_fraction): `full_fraction` is the image fraction a victim must fill for full
    confidence (0.05: a 0.2 m victim about 1 m ahead at the defaults). Bearing and range
    get Gaussian noise with sigmas bearing_noise (rad) and range_noise (m).

    Extent: each blob also gets its measured size (`blob_extent`, from the depth of its own
    pixels, without noise and without a draw from the generator, so it changes none of the
    other readings of a seed): the mapper's person gate (msg_defs.assembler) reads it. The
    detector itself still reports every grey blob. The size is that of the blob's object at
    its reported range: the Euclidean cluster (`cluster_tolerance` m between neighbouring
    pixels' points) of its median-depth pixel, as a depth detector clusters its points; a
    grey object farther back that touches it in the image is not measured with it.

    Range limit: a blob is reported only when its median depth (the distance along the
    optical axis, so the limit is the view frustum's far plane) is at most `detection_range`
    m; the default is the far clip plane, beyond which nothing is rendered. The detector
    sees colour, not people: a decoy in the victims' grey is reported like one.
    """

    width: int = 80
    height: int = 60
    hfov_deg: float = 60.0
    near: float = 0.02
    far: float = 8.0
    mount_height: float = 0.08
    mount_forward: float | None = None
    full_fraction: float = 0.05
    min_blob_pixels: int = 3
    grey_tolerance: int = 16
    grey_min: int = 60
    grey_max: int = 235
    bearing_noise: float = 0.01
    range_noise: float = 0.03
    detection_range: float = 8.0
    cluster_tolerance: float = 0.12

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise SimConfigError('camera width and height must be >= 2 pixels')
        if not (0 < self.hfov_deg < 180):
            raise SimConfigError('camera hfov_deg must be in (0, 180)')
        if not (0 < self.near < self.far):
            raise SimConfigError('camera clip planes must satisfy 0 < near < far')
        if not (0 < self.full_fraction <= 1):
            raise SimConfigError('camera full_fraction must be in (0, 1]')
        if not (self.near < self.detection_range <= self.far):
            raise SimConfigError(f'camera detection_range must be in (near, far] = '
                                 f'({self.near:g}, {self.far:g}] m, got {self.detection_range!r}')
        if not self.cluster_tolerance > 0:
            raise SimConfigError(f'camera cluster_tolerance must be > 0 m (inf: the whole '
                                 f'blob), got {self.cluster_tolerance!r}')


def victim_mask(rgb: np.ndarray, config: CameraConfig) -> np.ndarray:
    """Boolean (h, w) mask of victim-coloured (light grey) pixels of an RGB image."""
    r, g, b = rgb[:, :, 0], rgb[:, :, 1], rgb[:, :, 2]
    hi = np.maximum(np.maximum(r, g), b)
    lo = np.minimum(np.minimum(r, g), b)
    return ((hi - lo) <= config.grey_tolerance) & (lo >= config.grey_min) & (
        hi <= config.grey_max)


def object_pixels(rows: np.ndarray, cols: np.ndarray, points: np.ndarray, seed: int,
                  tolerance: float) -> np.ndarray:
    """Boolean mask of a blob's pixels (image `rows`, `cols`; `points` their (n, 3) surface
    points, m) on the object of pixel `seed`: linked to it through 4-connected neighbours
    whose points lie within `tolerance` m of each other.

    Modelled on the Euclidean clustering of a depth camera's people detector: PCL's
    ground-based people detector (pcl::people::GroundBasedPeopleDetectionApp) joins points
    within twice its 0.06 m voxel, 0.12 m, into one cluster. Neighbouring pixels on one
    object lie closer than that within the camera's range (a person's limb at 4 m: 0.12 m
    at most), two objects one behind the other do not: a person against a wall with another
    person or a decoy farther along it, touching them in the image, is measured alone.
    """
    n = len(rows)
    if n < 2 or not math.isfinite(tolerance):
        return np.ones(n, dtype=bool)
    r0, c0 = int(rows.min()), int(cols.min())
    index = np.full((int(rows.max()) - r0 + 1, int(cols.max()) - c0 + 1), -1, dtype=np.intp)
    index[rows - r0, cols - c0] = np.arange(n)
    pairs = [np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], axis=1),
             np.stack([index[:-1, :].ravel(), index[1:, :].ravel()], axis=1)]
    ab = np.concatenate(pairs)
    ab = ab[(ab[:, 0] >= 0) & (ab[:, 1] >= 0)]
    near = np.linalg.norm(points[ab[:, 0]] - points[ab[:, 1]], axis=1) <= tolerance
    ab = ab[near]
    graph = coo_matrix((np.ones(len(ab)), (ab[:, 0], ab[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return np.asarray(labels == labels[seed])


class Camera:
    """Renders the robot's view and turns victim-coloured blobs into detections."""

    def __init__(self, physics: PhysicsWorld, config: CameraConfig, robot_radius: float) -> None:
        self.physics = physics
        self.config = config
        self.forward = robot_radius + 0.01 if config.mount_forward is None else config.mount_forward
        self.vfov_deg = hfov_to_vfov(config.hfov_deg, config.width, config.height)
        self._tan_h = math.tan(math.radians(config.hfov_deg) / 2)
        self._tan_v = math.tan(math.radians(self.vfov_deg) / 2)

    def render(self, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """RGB image and linear depth (m) seen from the robot at `pose`."""
        c = self.config
        cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
        eye = [pose.x + self.forward * cy, pose.y + self.forward * sy, c.mount_height]
        target = [eye[0] + cy, eye[1] + sy, c.mount_height]
        return self.physics.render(eye, target, width=c.width, height=c.height,
                                   vfov_deg=self.vfov_deg, near=c.near, far=c.far)

    def detect_in_image(self, rgb: np.ndarray, depth: np.ndarray,
                        rng: np.random.Generator) -> list[Detection]:
        """Detections from an image alone (RGB + depth): one per victim-coloured blob."""
        c = self.config
        labels, n = ndimage.label(victim_mask(rgb, c), structure=FOUR_CONNECTED)
        if n == 0:
            return []
        total = float(c.width * c.height)
        out = []
        for k, sl in enumerate(ndimage.find_objects(labels), start=1):
            if sl is None:
                continue
            rows, cols = np.nonzero(labels[sl] == k)
            npx = int(rows.size)
            if npx < c.min_blob_pixels:
                continue
            rows = rows + sl[0].start
            cols = cols + sl[1].start
            u = (cols.mean() + 0.5) / c.width * 2 - 1
            v = 1 - (rows.mean() + 0.5) / c.height * 2
            z_depth = float(np.median(depth[rows, cols]))
            if z_depth > c.detection_range:
                continue
            bearing = -math.atan(u * self._tan_h)
            rng_ = z_depth / math.cos(bearing)
            nb, nr = rng.normal(0.0, 1.0, 2)
            bearing_n = bearing + c.bearing_noise * float(nb)
            range_n = max(0.0, rng_ + c.range_noise * float(nr))
            z = c.mount_height + z_depth * v * self._tan_v
            conf = min(1.0, npx / total / c.full_fraction)
            span, top = self.blob_extent(rows, cols, depth[rows, cols], bearing)
            out.append(Detection(self.forward + range_n * math.cos(bearing_n),
                                 range_n * math.sin(bearing_n), z, conf, bearing_n, range_n,
                                 npx, span, top))
        return out

    def blob_extent(self, rows: np.ndarray, cols: np.ndarray, depth: np.ndarray,
                    bearing: float) -> tuple[float, float]:
        """(span, top) in metres of one blob: the points of its object at its reported range.

        Every pixel centre is back-projected to the surface point it shows (forward = its
        linear depth, left = -depth u tan(hfov/2), up = mount_height + depth v tan(vfov/2)).
        The object is the blob's pixels linked, 4-connected neighbour to neighbour, by points
        within `cluster_tolerance` of each other (`object_pixels`) that hold the pixel nearest
        the blob's median depth (the depth its range is reported from). `span` is the spread
        of its points across the blob's line of sight (`bearing`, the noise-free one):
        horizontal, perpendicular to the ray to the blob; `top` is the highest point's height
        above the floor. Pixel centres lie on the object, so both are at most its true size
        (short of it by up to a pixel's footprint, 1.4 cm at 1 m with the defaults): a blob cut
        by the image's edge or by an occluder only measures smaller. Two grey objects that
        touch in the image without a depth step between them measure as one.
        """
        c = self.config
        u = (cols + 0.5) / c.width * 2.0 - 1.0
        v = 1.0 - (rows + 0.5) / c.height * 2.0
        left = -depth * u * self._tan_h
        up = c.mount_height + depth * v * self._tan_v
        keep = object_pixels(rows, cols, np.stack([depth, left, up], axis=1),
                             int(np.argmin(np.abs(depth - np.median(depth)))),
                             c.cluster_tolerance)
        depth, left, up = depth[keep], left[keep], up[keep]
        across = left * math.cos(bearing) - depth * math.sin(bearing)
        return float(across.max() - across.min()), float(up.max())

    def detect(self, pose: Pose2D, rng: np.random.Generator) -> list[Detection]:
        """Look from `pose` and report every person seen ([] = looked and saw nobody)."""
        rgb, depth = self.render(pose)
        return self.detect_in_image(rgb, depth, rng)
