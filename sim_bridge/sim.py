"""The simulation loop: it owns time (fixed step, integer step counter, integer
nanosecond stamps), samples each sensor on its own period of steps, asks the controller
for wheel speeds and moves the robot. One `SensorFrame` per step.

All randomness comes from numpy Generators spawned from the seed (one per sensor and one
for the controller), so the same world, config and seed give the same frames to the bit.
The streams are the children of `np.random.SeedSequence(seed).spawn(STREAMS)` in a fixed
order: GPS white noise, IMU, IR, camera, controller, then odometry slip and GPS faults,
then odometry faults and IMU (gyro) faults, then the odometry's contact slip, then the
magnetometer (sim_bridge.magnetometer; off by default). Spawned
children depend only on their index, so the streams added later leave the earlier ones, and
so every older reading, bit-identical to the runs before they existed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from types import TracebackType
from typing import Any, Final, Literal

import numpy as np

from sim_bridge.controllers import Controller, Idle, PurePursuit, RandomWheels, ReactiveExplorer
from sim_bridge.errors import SimConfigError
from sim_bridge.gps_faults import FAULT_FIELDS, preset_values
from sim_bridge.imu_faults import IMU_FAULT_FIELDS, imu_preset_values
from sim_bridge.magnetometer import HeadingReading, Magnetometer, MagnetometerConfig
from sim_bridge.odom_faults import ODOM_FAULT_FIELDS, odom_preset_values
from sim_bridge.odometry import OdometryConfig, OdometryReading, WheelOdometer
from sim_bridge.physics import PhysicsWorld
from sim_bridge.robot import DiffDriveRobot, Pose2D, RobotConfig, WheelCommand
from sim_bridge.sensors import (
    Camera,
    CameraConfig,
    Detection,
    Gps,
    GpsConfig,
    GpsReading,
    Imu,
    ImuConfig,
    ImuReading,
    IrArray,
    IrConfig,
    IrReading,
)
from sim_bridge.world_spec import WorldSpec

ControllerName = Literal['path', 'explore', 'frontier', 'random', 'idle']
CONTROLLERS: Final = ('path', 'explore', 'frontier', 'random', 'idle')
NS_PER_S: Final = 1_000_000_000
NO_COMMAND: Final = WheelCommand(0.0, 0.0)
#: Generator streams spawned from the seed; see the module docstring for their order.
STREAMS: Final = 11
SENSORS: Final = ('gps', 'imu', 'ir', 'camera', 'odom', 'heading')


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Step length (ns), sensor rates (Hz, 0 = off), controller choice and the parts' configs.

    A rate must divide the step rate into a whole number of steps (e.g. 5, 10, 20 Hz with
    the default 100 Hz step); `odom_rate_hz` is the wheel odometry's (on by default; it
    integrates every step whatever its rate), `heading_rate_hz` the magnetometer's absolute
    heading (sim_bridge.magnetometer; 0, off, by default). `controller` is 'path' (pure
    pursuit through the world's scripted path), 'explore' (IR-only reactive explorer),
    'frontier' (to the mapper's goals: the Simulation is given the controller, built with its
    map by csom_mapper.pipeline.exploring), 'random' or 'idle'; `time_limit` (s) ends the
    explorers' runs.
    """

    dt_ns: int = 10_000_000
    gps_rate_hz: float = 5.0
    imu_rate_hz: float = 20.0
    ir_rate_hz: float = 10.0
    camera_rate_hz: float = 10.0
    odom_rate_hz: float = 20.0
    heading_rate_hz: float = 0.0
    controller: ControllerName = 'path'
    speed: float = 0.3
    time_limit: float = math.inf
    robot: RobotConfig = field(default_factory=RobotConfig)
    ir: IrConfig = field(default_factory=IrConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    odom: OdometryConfig = field(default_factory=OdometryConfig)
    magnetometer: MagnetometerConfig = field(default_factory=MagnetometerConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.dt_ns, int) or self.dt_ns <= 0:
            raise SimConfigError(f'dt_ns must be a positive integer, got {self.dt_ns!r}')
        for name in SENSORS:
            self.period_steps(getattr(self, f'{name}_rate_hz'), f'{name}_rate_hz')
        if self.controller not in CONTROLLERS:
            raise SimConfigError(f'unknown controller {self.controller!r}')

    def period_steps(self, rate_hz: float, name: str = 'rate') -> int:
        """Steps between two samples of a sensor at rate_hz (0 = never)."""
        if rate_hz == 0:
            return 0
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise SimConfigError(f'{name} must be >= 0, got {rate_hz!r}')
        exact = NS_PER_S / (rate_hz * self.dt_ns)
        period = round(exact)
        if period < 1 or abs(period - exact) > 1e-6 * exact:
            raise SimConfigError(f'{name} = {rate_hz} Hz is not a whole number of '
                                 f'{self.dt_ns} ns steps')
        return period

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> SimConfig:
        """Build from nested plain mappings (e.g. CLI or YAML): {'gps': {'model': ...}, ...}.

        `gps`, `odom` and `imu` may name a fault preset, {'faults': 'realistic', ...}: its
        knobs are the base that the other keys of the mapping override.
        """
        parts = {'robot': RobotConfig, 'ir': IrConfig, 'gps': GpsConfig, 'imu': ImuConfig,
                 'camera': CameraConfig, 'odom': OdometryConfig,
                 'magnetometer': MagnetometerConfig}
        known = {f.name for f in fields(cls)}
        kw: dict[str, Any] = {}
        for key, val in values.items():
            if key not in known:
                raise SimConfigError(f'unknown simulation parameter {key!r}')
            if key in parts and isinstance(val, Mapping):
                sub = parts[key]
                if key in _PRESETS and 'faults' in val:
                    val = _with_preset(key, val)
                sub_known = {f.name for f in fields(sub)}
                bad = set(val) - sub_known
                if bad:
                    raise SimConfigError(f'unknown {key} parameter(s): {sorted(bad)}')
                if key == 'ir' and 'angles_deg' in val:
                    val = {**val, 'angles_deg': tuple(val['angles_deg'])}
                val = sub(**val)
            kw[key] = val
        return cls(**kw)


# part -> the preset values of a fault preset's name, for `from_mapping`.
_PRESETS: Final = {'gps': preset_values, 'odom': odom_preset_values, 'imu': imu_preset_values}


def _with_preset(part: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """A part's mapping with its 'faults' preset expanded under its explicit keys."""
    explicit = {k: v for k, v in values.items() if k != 'faults'}
    return {**_PRESETS[part](str(values['faults'])), **explicit}


def with_gps_faults(config: SimConfig, preset: str, **knobs: float) -> SimConfig:
    """A copy of config with a GPS fault preset, and any single knobs over it."""
    bad = set(knobs) - set(FAULT_FIELDS)
    if bad:
        raise SimConfigError(f'unknown GPS fault knob(s): {sorted(bad)}')
    fields: dict[str, Any] = {**preset_values(preset), **knobs}  # names checked by replace
    return replace(config, gps=replace(config.gps, **fields))


def with_odom_faults(config: SimConfig, preset: str, **knobs: float) -> SimConfig:
    """A copy of config with an odometry fault preset, and any single knobs over it."""
    bad = set(knobs) - set(ODOM_FAULT_FIELDS)
    if bad:
        raise SimConfigError(f'unknown odometry fault knob(s): {sorted(bad)}')
    fields: dict[str, Any] = {**odom_preset_values(preset), **knobs}
    return replace(config, odom=replace(config.odom, **fields))


def with_imu_faults(config: SimConfig, preset: str, **knobs: float) -> SimConfig:
    """A copy of config with an IMU fault preset, and any single knobs over it."""
    bad = set(knobs) - set(IMU_FAULT_FIELDS)
    if bad:
        raise SimConfigError(f'unknown IMU fault knob(s): {sorted(bad)}')
    fields: dict[str, Any] = {**imu_preset_values(preset), **knobs}
    return replace(config, imu=replace(config.imu, **fields))


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """What happened at one step. Sensor fields are None unless that sensor was due.

    `true_pose` is for ground truth only (never for the mapper); `detections` == [] means
    the camera looked and saw nobody; `command` is the wheel command applied after it;
    `odom` is the wheel odometry at this step's time (before the command is applied),
    `heading` the magnetometer's.
    """

    step: int
    stamp_ns: int
    true_pose: Pose2D
    gps: GpsReading | None = None
    imu: ImuReading | None = None
    ir: list[IrReading] | None = None
    detections: list[Detection] | None = None
    command: WheelCommand = NO_COMMAND
    odom: OdometryReading | None = None
    heading: HeadingReading | None = None


class Simulation:
    """A world, a robot, its sensors and a controller in a private PyBullet client.

    Use as a context manager (or call close()); `step()` returns one frame and advances,
    `run(duration_s)` yields frames. `controller` overrides the config's choice.
    """

    def __init__(self, world: WorldSpec, config: SimConfig | None = None, seed: int = 0, *,
                 controller: Controller | None = None,
                 start_pose: Pose2D | None = None,
                 streams: np.random.SeedSequence | None = None,
                 physics: PhysicsWorld | None = None,
                 path: Sequence[tuple[float, float]] | None = None) -> None:
        """`streams` is the root the generators spawn from (default SeedSequence(seed)),
        `physics` a world another owner shares (sim_bridge.team: a robot's view of it), `path`
        the scripted route instead of the world's own."""
        self.world = world
        self.path = tuple(world.path if path is None else path)
        self.config = config = config or SimConfig()
        self.seed = int(seed)
        c = config
        self.dt_ns = c.dt_ns
        self.dt = c.dt_ns / NS_PER_S
        self.periods = {name: c.period_steps(getattr(c, f'{name}_rate_hz'), f'{name}_rate_hz')
                        for name in SENSORS}
        root = np.random.SeedSequence(self.seed) if streams is None else streams
        gens = [np.random.Generator(np.random.PCG64(s)) for s in root.spawn(STREAMS)]
        self._rng_gps, self._rng_imu, self._rng_ir, self._rng_cam, rng_ctl = gens[:5]
        self._rng_odom, rng_gps_faults, rng_odom_faults, rng_imu_faults = gens[5:9]
        rng_contact, rng_magnetometer = gens[9], gens[10]
        self.physics = physics or PhysicsWorld(world, robot_radius=c.robot.radius)
        try:
            self.ir = IrArray(self.physics, c.ir, c.robot.radius)
            gps_period = self.periods['gps'] * self.dt
            self.gps = Gps(c.gps, period_s=gps_period or self.dt, fault_rng=rng_gps_faults)
            self.odometer = WheelOdometer(c.odom, c.robot.wheel_base,
                                          fault_rng=rng_odom_faults, contact_rng=rng_contact)
            imu_period = self.periods['imu'] * self.dt
            self.imu = Imu(c.imu, period_s=imu_period or self.dt, fault_rng=rng_imu_faults)
            self.camera = Camera(self.physics, c.camera, c.robot.radius)
            self.magnetometer = (Magnetometer(world, c.magnetometer, rng_magnetometer)
                                 if self.periods['heading'] > 0 else None)
            if start_pose is None:
                yaw = 0.0
                if len(self.path) >= 2:
                    (ax, ay), (bx, by) = self.path[0], self.path[1]
                    yaw = math.atan2(by - ay, bx - ax)
                start_pose = Pose2D(world.entrance[0], world.entrance[1], yaw)
            self.robot = DiffDriveRobot(self.physics, c.robot, start_pose)
            self.controller = controller or self._make_controller(rng_ctl)
        except Exception:
            self.physics.close()
            raise
        self.step_count = 0
        self._last_ir: list[IrReading] | None = None

    def _make_controller(self, rng: np.random.Generator) -> Controller:
        c = self.config
        if c.controller == 'path':
            if len(self.path) < 2:
                raise SimConfigError(f'world {self.world.name!r} has no scripted path; '
                                     "use controller='explore'")
            return PurePursuit(self.path, c.robot, speed=c.speed)
        if c.controller == 'explore':
            return ReactiveExplorer(c.robot, rng, speed=c.speed, time_limit=c.time_limit)
        if c.controller == 'frontier':
            raise SimConfigError("controller 'frontier' drives to a map's goals: run it with its "
                                 'mapper (csom_mapper.pipeline.exploring.exploring_simulation)')
        if c.controller == 'random':
            return RandomWheels(c.robot, rng)
        return Idle()

    @property
    def stamp_ns(self) -> int:
        """Sim time of the next frame, in integer nanoseconds."""
        return self.step_count * self.dt_ns

    @property
    def done(self) -> bool:
        """True once the controller has finished (path end reached, time limit)."""
        return bool(self.controller.done)

    def _due(self, name: str) -> bool:
        p = self.periods[name]
        return p > 0 and self.step_count % p == 0

    def step(self) -> SensorFrame:
        """Sample the due sensors at the current pose, apply the controller, advance one step."""
        k = self.step_count
        pose = self.robot.pose
        gps = self.gps.read(pose, self._rng_gps) if self._due('gps') else None
        imu = self.imu.read(pose, self.robot.angular, self._rng_imu) if self._due('imu') else None
        ir = None
        if self._due('ir'):
            ir = self.ir.read(pose, self._rng_ir)
            self._last_ir = ir
        det = self.camera.detect(pose, self._rng_cam) if self._due('camera') else None
        odom = self.odometer.reading() if self._due('odom') else None
        heading = (self.magnetometer.read(pose)
                   if self.magnetometer is not None and self._due('heading') else None)
        cmd = self.controller.command(pose, self._last_ir, k * self.dt)
        after = self.robot.step(cmd, self.dt)
        if self.periods['odom'] > 0:
            self.odometer.update(pose, after, self.dt, self._rng_odom,
                                 commanded=self.robot.commanded * self.dt,
                                 blocked=self.robot.blocked)
        self.step_count = k + 1
        return SensorFrame(k, k * self.dt_ns, pose, gps, imu, ir, det, cmd, odom, heading)

    def run(self, duration_s: float, *, stop_when_done: bool = False) -> Iterator[SensorFrame]:
        """Yield the frames of the next `duration_s` seconds of sim time (whole steps)."""
        n = round(duration_s * NS_PER_S / self.dt_ns)
        for _ in range(n):
            if stop_when_done and self.done:
                return
            yield self.step()

    def close(self) -> None:
        """Release the PyBullet client."""
        self.physics.close()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def with_rates(config: SimConfig, **rates_hz: float) -> SimConfig:
    """A copy of config with some sensor rates changed, e.g. with_rates(c, camera=0)."""
    fields: dict[str, Any] = {f'{k}_rate_hz': v for k, v in rates_hz.items()}  # checked by replace
    return replace(config, **fields)
