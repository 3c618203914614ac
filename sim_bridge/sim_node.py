"""sim_node: the PyBullet debris world as a ROS 2 node (a thin adapter over sim_bridge.sim).

Steps the simulation on a steady-clock timer, `real_time_factor` times real time (0 = as
fast as the machine goes), and publishes every contract topic through
msg_defs.sim_messages (the same messages `csom simulate` writes to bags), /clock from
its integer step counter, and sim/ground_truth once, transient local.
"""

from __future__ import annotations

import time
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher

from csom_mapper.ros.node_params import declare_parameter
from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RclpyTypes
from sim_bridge.errors import SimError
from sim_bridge.gps_faults import FAULT_FIELDS, GPS_FAULT_PRESETS
from sim_bridge.sim import SimConfig, Simulation
from sim_bridge.world import load_world

_BATCH_WALL_S = 0.02  # at most this much wall time stepping per timer callback


class SimNode(Node):
    """Publishers, one steady timer, and the Simulation it steps."""

    def __init__(self) -> None:
        super().__init__('sim_node')
        p = self._declare
        world_file = p('world_file', 'paper', "world YAML path, or a name in config/worlds")
        seed = p('seed', 0, 'seed of all sensor noise and the controller', (0, 2**31 - 1))
        controller = p('controller', 'path', "'path' (scripted), 'explore' (IR only), "
                       "'random' or 'idle'")
        self.rtf = float(p('real_time_factor', 1.0, '1 = real time, 0 = as fast as possible',
                           (0.0, 1000.0)))
        rates = {name: float(p(f'{name}_rate', default, f'{name} rate (Hz, 0 = off)', (0.0, 100.0)))
                 for name, default in (('gps', 5.0), ('imu', 20.0), ('ir', 10.0),
                                       ('camera', 10.0))}
        gps_model = p('gps_model', 'uniform', "'uniform' (the paper) or 'gaussian'")
        gps_noise = float(p('gps_noise', 0.1, 'GPS noise: uniform half-width or sigma (m)',
                            (0.0, 100.0)))
        ir_noise = float(p('ir_noise', 0.005, 'IR range noise amplitude (m)', (0.0, 1.0)))
        gps_faults = p('gps_faults', 'none', 'GPS fault preset: '
                       + ', '.join(f"'{k}'" for k in GPS_FAULT_PRESETS))
        fault_knobs = {name: v for name in FAULT_FIELDS
                       if (v := self._declare_override(f'gps_{name}')) is not None}
        odometry = bool(p('odometry', True, 'publish wheel odometry on odom'))
        odom_rate = float(p('odom_rate', 20.0, 'odometry rate (Hz)', (0.0, 100.0)))
        odom_slip = float(p('odom_slip', 0.02, 'wheel slip: std of each wheel\'s travel per '
                            'step, as a fraction of it', (0.0, 0.5)))
        datum = [float(v) for v in p('datum', list(DEFAULT_DATUM),
                                     '[lat, lon, alt] of the entrance')]
        self.duration = float(p('duration', 0.0, 'sim seconds to run (0 = no limit)',
                                (0.0, 1e9)))
        self.exit_at_path_end = bool(p('exit_at_path_end', False,
                                       'shut down when the controller is done'))
        clock_every = int(p('clock_every', 1, 'publish /clock every this many steps', (1, 1000)))
        self.wait_for_subscribers = bool(p(
            'wait_for_subscribers', False, 'hold time still until the GPS, IR and detection '
            'topics have a subscriber (so a mapper started alongside misses nothing)'))
        if self.rtf < 0.0:
            raise SimError(f'real_time_factor must be >= 0, got {self.rtf}')
        if seed < 0:
            raise SimError(f'seed must be >= 0, got {seed}')
        if clock_every < 1:
            raise SimError(f'clock_every must be >= 1, got {clock_every}')
        if len(datum) != 3:
            raise SimError(f'datum must be [lat, lon, alt], got {datum}')
        world = load_world(world_file)
        config = SimConfig.from_mapping({
            'controller': controller,
            **{f'{k}_rate_hz': v for k, v in rates.items()},
            'odom_rate_hz': odom_rate if odometry else 0.0,
            'gps': {'model': gps_model, 'horizontal': gps_noise, 'vertical': gps_noise,
                    'faults': gps_faults, **fault_knobs},
            'ir': {'noise': ir_noise},
            'odom': {'slip': odom_slip},
        })
        self.sim = Simulation(world, config, seed)
        self.messages = SimMessages(RclpyTypes(), datum=(datum[0], datum[1], datum[2]),
                                    clock_every=clock_every)
        self.pubs: dict[str, Publisher] = {}
        odom = (contract.ODOMETRY,) if config.odom_rate_hz > 0 else ()
        for spec in (contract.CLOCK, contract.GPS_FIX, *odom, contract.IMU, *contract.IR_TOPICS,
                     contract.DETECTIONS, contract.GROUND_TRUTH):
            msg_type = self.messages.T.get(spec.msg_type)
            self.pubs[spec.name] = self.create_publisher(msg_type, spec.name,
                                                         to_rclpy_qos(spec.pub_qos))
        gt = self.messages.ground_truth(world)
        self.pubs[gt.topic].publish(gt.msg)
        self.finished = False
        self._t0 = time.monotonic()
        self._last_report = self._t0
        period = 0.001 if self.rtf == 0.0 else min(self.sim.dt / self.rtf, 0.01)
        self.create_timer(period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        odom_text = f'{config.odom_rate_hz:g} Hz' if config.odom_rate_hz > 0 else 'off'
        self.get_logger().info(
            f'world {world.name!r} ({len(world.victims)} victims), seed {seed}, controller '
            f'{controller}, real_time_factor {self.rtf:g}, GPS faults {gps_faults!r}, '
            f'odometry {odom_text}')

    def _declare(self, name: str, default: Any, text: str,
                 limits: tuple[float, float] | None = None) -> Any:
        """Declare a read-only parameter, with its range when it has one."""
        d = ParameterDescriptor(description=text, read_only=True)
        if limits is not None and isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(limits[0]), to_value=float(limits[1]), step=0.0)]
        elif limits is not None and isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(limits[0]), to_value=int(limits[1]),
                                            step=1)]
        return declare_parameter(self, name, default, d).value

    def _declare_override(self, name: str) -> float | None:
        """A read-only float with no default: None unless given (then it overrides the
        gps_faults preset's value of that knob)."""
        d = ParameterDescriptor(description=f'GPS fault knob {name[4:]}, overrides the '
                                'gps_faults preset when set', read_only=True)
        value = declare_parameter(self, name, Parameter.Type.DOUBLE, d).value
        return None if value is None else float(value)

    def _tick(self) -> None:
        """Step until sim time catches up with rtf x wall time (or a wall-time batch ends)."""
        if self.finished or not self._started():
            return
        start = time.monotonic()
        if self.rtf > 0.0:
            target = int((start - self._t0) * self.rtf / self.sim.dt)
        else:
            target = self.sim.step_count + 1_000_000
        while self.sim.step_count < target and time.monotonic() - start < _BATCH_WALL_S:
            if self._end_reached():
                return
            frame = self.sim.step()
            for m in self.messages.frame_messages(frame):
                self.pubs[m.topic].publish(m.msg)
        now = time.monotonic()
        if now - self._last_report >= 5.0:
            sim_s = self.sim.step_count * self.sim.dt
            self.get_logger().info(f'sim time {sim_s:.1f} s ({sim_s / (now - self._t0):.1f}x '
                                   'real time)')
            self._last_report = now

    def _started(self) -> bool:
        if not self.wait_for_subscribers:
            return True
        # Every input a mapper always reads; the IMU only serves the projected victim mode.
        optional = (contract.CLOCK.name, contract.GROUND_TRUTH.name, contract.IMU.name,
                    contract.ODOMETRY.name)
        sensors = [pub for name, pub in self.pubs.items() if name not in optional]
        if all(pub.get_subscription_count() > 0 for pub in sensors):
            self.wait_for_subscribers = False
            self._t0 = time.monotonic()
            self.get_logger().info('every sensor topic has a subscriber: starting')
            return True
        return False

    def _end_reached(self) -> bool:
        sim_s = self.sim.step_count * self.sim.dt
        if (self.duration > 0.0 and sim_s >= self.duration) or (
                self.exit_at_path_end and self.sim.done):
            self.finished = True
            why = 'controller done' if self.sim.done else 'duration reached'
            self.get_logger().info(f'{why} at sim time {sim_s:.2f} s; stopping')
            return True
        return False

    def close(self) -> None:
        """Release the PyBullet client."""
        self.sim.close()


def main(args: list[str] | None = None) -> int:
    """Console script `sim_node` (ros2 run csom_mapper sim_node)."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SimNode()
        while rclpy.ok() and not node.finished:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (SimError, ParameterException) as exc:
        print(f'sim_node: {exc}', flush=True)
        code = 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
