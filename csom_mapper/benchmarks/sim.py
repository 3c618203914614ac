"""`csom bench sim`: how much faster than real time the paper world runs with the camera on."""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from typing import Any

from csom_mapper.benchmarks.targets import SIM_X_REAL_TIME
from sim_bridge.sim import SimConfig, Simulation
from sim_bridge.world import load_world


def bench_sim(args: argparse.Namespace | None = None) -> dict[str, Any]:
    """Run `world` (default paper) for `duration` s of sim time (default 30) with the camera
    at `camera_rate` Hz (default 10) and the path controller; return the real-time factor
    (sim seconds per wall second; excludes loading the world and building the bodies)."""
    world_name = getattr(args, 'world', None) or 'paper'
    duration = float(getattr(args, 'duration', None) or 30.0)
    camera_rate = getattr(args, 'camera_rate', None)
    seed = int(getattr(args, 'seed', None) or 0)
    world = load_world(world_name)
    config = replace(SimConfig(), camera_rate_hz=10.0 if camera_rate is None else camera_rate)
    with Simulation(world, config, seed) as sim:
        steps = detections = 0
        start = time.perf_counter()
        for frame in sim.run(duration):
            steps += 1
            detections += len(frame.detections or ())
        wall = time.perf_counter() - start
    return {'real_time_factor': duration / wall, 'sim_seconds': duration,
            'wall_seconds': wall, 'steps': steps, 'camera_rate_hz': config.camera_rate_hz,
            'detections': detections, 'world': world.name}


def run(args: argparse.Namespace) -> int:
    """`csom bench sim`: the paper world with the camera at 10 Hz; real_time_factor last."""
    result = bench_sim(argparse.Namespace(world='paper', duration=args.duration or 30.0,
                                          camera_rate=10.0, seed=args.seed))
    print(f'{result["world"]}: {result["sim_seconds"]:g} s of sim time in '
          f'{result["wall_seconds"]:.2f} s wall, {result["steps"]} steps, camera '
          f'{result["camera_rate_hz"]:g} Hz: {result["real_time_factor"]:.1f}x real time'
          f'{SIM_X_REAL_TIME.mark(result["real_time_factor"])}')
    if args.json:
        print(json.dumps({'real_time_factor': round(result['real_time_factor'], 2)}))
    return 0


def main(argv: list[str] | None = None) -> None:
    """Print the real-time factor (MISSED beside it below target), then bench_sim's result as
    JSON: `python -m csom_mapper.benchmarks.sim [--duration 30]`."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('--world', default='paper')
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--camera-rate', type=float, default=10.0)
    parser.add_argument('--seed', type=int, default=0)
    result = bench_sim(parser.parse_args(argv))
    factor = result['real_time_factor']
    print(f'{result["world"]}: {factor:.1f}x real time{SIM_X_REAL_TIME.mark(factor)}')
    print(json.dumps(result))


if __name__ == '__main__':
    main()
