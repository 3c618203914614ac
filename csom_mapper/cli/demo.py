"""`csom demo`: the main job on the default world, as a user first sees it.

Runs sim_node and mapper_node over real DDS (loopback, a domain of its own) on the paper
world, faster than real time, until the robot reaches the end of its scripted path; then
asks the mapper for its graph (`csom/get_graph`) and to save it (`csom/save_map`), and
writes into --out: map.json, map.geojson (Nav2 route graph), map.png (the learned graph
over the ground-truth world, like the paper's Fig. 3b), and prints a short summary: nodes,
edges, and each victim found with its distance to the nearest true victim.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from csom_mapper.cli.launch import config_file, mapper_argv, sim_argv
from csom_mapper.cli.process_group import ChildSpec, ProcessGroup
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.mapfile import load_som, som_to_dict
from csom_mapper.formats.plotting import save_map_figure
from csom_mapper.pipeline.figures import mode_text, noise_text, walls_crossed
from csom_mapper.ros.ros_env import isolated_ros_env
from csom_mapper.ros.service_client import query_mapper
from sim_bridge.errors import SimError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.sim import SimConfig, Simulation
from sim_bridge.world import load_world

if TYPE_CHECKING:  # the sim is imported where the demo runs it
    from sim_bridge.world import WorldSpec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `csom demo`."""
    parser.add_argument('--out', type=Path, default=Path('runs/demo'),
                        help='folder for map.json, map.geojson, map.png (default: runs/demo)')
    parser.add_argument('--world', default='paper', help='world file or name (default: paper)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the sensor noise')
    parser.add_argument('--real-time-factor', type=float, default=8.0,
                        help='sim speed over real time (default 8; 0 = as fast as possible)')
    parser.add_argument('--timeout', type=float, default=300.0,
                        help='give up after this many wall seconds (default 300)')


def _true_trajectory(world: WorldSpec, seed: int) -> list[tuple[float, float]]:
    """The robot's true path, re-simulated headless: the sim is deterministic for a seed."""
    with Simulation(world, SimConfig(camera_rate_hz=0.0), seed) as sim:
        return [(f.true_pose.x, f.true_pose.y)
                for f in sim.run(3600.0, stop_when_done=True) if f.step % 10 == 0]


def run(args: argparse.Namespace) -> int:
    """Run both nodes to the end of the path, query and save the map, draw and summarise."""
    try:
        world = load_world(args.world)
    except SimError as exc:
        print(f'csom demo: {exc}', file=sys.stderr)
        return 2
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    map_file = (out / 'map.json').resolve()
    for stale in (map_file, map_file.with_suffix('.geojson')):
        stale.unlink(missing_ok=True)  # the mapper would resume from an old map
    env = isolated_ros_env()
    print(f'csom demo: world {world.name!r}, seed {args.seed}, ROS_DOMAIN_ID '
          f'{env["ROS_DOMAIN_ID"]} (localhost only), {args.real_time_factor:g}x real time',
          flush=True)
    group = ProcessGroup()
    t0 = time.monotonic()
    try:
        mapper = group.start(ChildSpec('mapper', mapper_argv(
            params=config_file('mapper.yaml'), map_file=map_file, extra=[]), env=env))
        sim = group.start(ChildSpec('sim', sim_argv(
            params=config_file('sim.yaml'), world=args.world, seed=args.seed,
            rtf=args.real_time_factor,
            extra=['exit_at_path_end:=true', 'wait_for_subscribers:=true']), env=env))
        while sim.poll() is None:
            if mapper.poll() is not None:
                print('csom demo: mapper_node ended early', file=sys.stderr)
                return 1
            if time.monotonic() - t0 > args.timeout:
                print(f'csom demo: no end of path within {args.timeout:g} s', file=sys.stderr)
                return 1
            time.sleep(0.1)
        if sim.returncode != 0:
            print(f'csom demo: sim_node failed ({sim.returncode})', file=sys.stderr)
            return 1
        time.sleep(1.0)  # the mapper applies what its reorder window holds once input stops
        graph, saved = query_mapper(env)
    except RuntimeError as exc:
        print(f'csom demo: {exc}', file=sys.stderr)
        return 1
    finally:
        group.stop_all()
    wall = time.monotonic() - t0
    som = load_som(map_file)
    if json.loads(json.dumps(som_to_dict(som))) != graph:
        print('csom demo: warning: get_graph and the saved map differ', file=sys.stderr)
    save_map_figure(out / 'map.png', som, world=world,
                    trajectory=_true_trajectory(world, args.seed),
                    through_walls=walls_crossed(som, GroundTruth(world)),
                    title=figure_title(world.name, args.seed, som))
    print(summary(som, world, wall_s=wall))
    map_path, geojson = saved.split()[:2]
    note = saved[saved.index(geojson) + len(geojson):]  # after a lossy run: what the map misses
    print(f'wrote {map_path}, {geojson}, {out / "map.png"}{note}')
    return 0


def _ros_parameters(path: Path) -> dict[str, Any]:
    """The `/**` ros__parameters of one of the package's parameter files."""
    doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    return dict(doc['/**']['ros__parameters'])


def figure_title(world: str, seed: int, som: ConstructiveSOM) -> str:
    """The run as map.png names it: world, seed, the sim's GPS (sim.yaml), the mapper's modes."""
    sim = _ros_parameters(config_file('sim.yaml'))
    node = _ros_parameters(config_file('mapper.yaml'))
    sensed = noise_text(gps_noise=float(sim['gps_noise']), gps_model=str(sim['gps_model']),
                        gps_faults=str(sim['gps_faults']), odometry=bool(sim['odometry']))
    mode = mode_text(pose_source=str(node['pose_source']),
                     victim_mode=som.params.victim_position_mode)
    return f'csom demo: {world} world, seed {seed}: {sensed}\n{mode}'


def summary(som: ConstructiveSOM, world: WorldSpec, *, wall_s: float) -> str:
    """Nodes, edges and each victim found with its distance to the nearest true victim."""
    stats = som.stats
    lines = [f'map: {stats["nodes"]} nodes ({stats["waypoints"]} waypoints, '
             f'{stats["victims"]} victims, {stats["fixed"]} fixed), {stats["edges"]} edges '
             f'({stats["trusted_edges"]} trusted); {stats["observations"]} observations in '
             f'{wall_s:.1f} s wall']
    reachable = set(som.reachable_victims())
    truth = [(v.x, v.y) for v in world.victims]
    for n in som.nodes:
        if n.kind is not NodeClass.VICTIM:
            continue
        d = min(math.dist(n.position[:2], t) for t in truth) if truth else math.nan
        lines.append(f'  victim {n.id} at ({n.position[0]:.2f}, {n.position[1]:.2f}) '
                     f'confidence {n.confidence:.2f}, {n.hits} hits: {d:.2f} m from the '
                     f'nearest true victim, {"" if n.id in reachable else "NOT "}reachable '
                     'from the entrance')
    found = sum(1 for t in truth if any(
        n.kind is NodeClass.VICTIM and math.dist(n.position[:2], t) <= 1.0 for n in som.nodes))
    lines.append(f'true victims with a victim node within 1 m: {found} of {len(truth)}')
    return '\n'.join(lines)
