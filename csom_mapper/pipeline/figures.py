"""What a map figure is drawn over and called, from what a run left behind.

- `walls_crossed`: the map's trusted edges whose straight segment runs more than
  THROUGH_WALL_M inside the wall and rubble footprints (`GroundTruth.through_wall`): the
  edges the `edges_through_walls` metric counts, which the figures draw red.
- `raw_trajectory`: a bag's pose input as read (GPS fixes in the map's ENU frame around its
  datum, or the odometry or pose positions in their frame), drawn faint beneath a map that
  has no true trajectory (the real bags).
- `noise_text`, `mode_text`: the parts of a title that name how the run was sensed and mapped.
- `replay_figure` (`save_replay_figure` writes it): `csom replay`'s map.png. A bag from
  `csom simulate` (world.yaml, run.json beside it) is drawn over its world and true
  trajectory, red edges through walls, titled with its seed and noise; any other bag over
  its raw trajectory, titled by its name.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import open_bag
from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.plotting import map_figure, save_figure
from csom_mapper.pipeline.channels import bag_namespaces
from msg_defs import parsers

if TYPE_CHECKING:  # the ground truth is imported where a simulated run's figure needs it
    from matplotlib.figure import Figure

    from sim_bridge.ground_truth import GroundTruth

__all__ = ['RAW_LABELS', 'mode_text', 'noise_text', 'raw_trajectory', 'replay_figure',
           'save_replay_figure', 'walls_crossed']

#: The channel whose messages make the raw trajectory, per pose source, and its legend label.
RAW_CHANNEL = {'fused': 'gps', 'gps': 'gps', 'odometry': 'odometry', 'pose': 'pose'}
RAW_LABELS = {'gps': 'raw GPS fixes', 'odometry': 'raw odometry', 'pose': 'raw poses'}

Point = tuple[float, float]


def walls_crossed(som: ConstructiveSOM, gt: GroundTruth) -> list[tuple[int, int]]:
    """Trusted edges (a, b) through a wall by the ground truth, as edges_through_walls counts."""
    pos = {n.id: (n.position[0], n.position[1]) for n in som.nodes}
    return [(e.a, e.b) for e in som.trusted_edges() if gt.through_wall(pos[e.a], pos[e.b])]


def _positions(messages: Iterable[Any], channel: str,
               datum: Sequence[float] | None) -> Iterable[Point]:
    """(x, y) of each valid pose message of `channel`; fixes need the map's datum."""
    if channel == 'gps':
        if datum is None:
            return
        frame = EnuFrame(*datum)
        for msg in messages:
            fix = parsers.parse_navsatfix(msg)
            if not isinstance(fix, parsers.Rejection):
                alt = fix.altitude if math.isfinite(fix.altitude) else frame.datum.alt
                east, north, _ = frame.to_enu(fix.latitude, fix.longitude, alt)
                yield east, north
        return
    parse = parsers.parse_odometry if channel == 'odometry' else parsers.parse_pose_stamped
    for msg in messages:
        reading = parse(msg)
        if not isinstance(reading, parsers.Rejection):
            yield reading.x, reading.y


def raw_trajectory(bag_path: str | Path, topic: str, channel: str,
                   datum: Sequence[float] | None) -> list[Point]:
    """The positions of one pose topic of a bag, in the map's frame (see `_positions`)."""
    with open_bag(bag_path) as bag:
        decoded = (bag.deserialize(m) for m in bag.messages([topic]))
        return list(_positions(decoded, channel, datum))


def noise_text(*, gps_noise: float, gps_model: str, gps_faults: str, odometry: bool) -> str:
    """'GPS 0.3 m uniform, faults none, odometry on': how a simulated run was sensed."""
    return (f'GPS {gps_noise:g} m {gps_model}, faults {gps_faults}, '
            f'odometry {"on" if odometry else "off"}')


def mode_text(*, pose_source: str, victim_mode: str, free_space_from: str | None = None) -> str:
    """'pose fused, free space from ir, victims projected': how the map was built."""
    free = f', free space from {free_space_from}' if free_space_from else ''
    return f'pose {pose_source}{free}, victims {victim_mode}'


def _simulated_run(bag_path: Path,
                   robot: str | None = None) -> tuple[Any, list[Point], dict[str, Any]]:
    """world.yaml, run.json's true trajectory and facts, where they sit next to the bag (a
    team run's: the `robot`'s trajectory)."""
    # The sim's modules only for a simulated run's figure: at the top they would add pybullet
    # (~0.3 s) to every replay.
    from csom_mapper.pipeline.simulate import RUN_FILE, WORLD_FILE, RunFileError, read_run_file
    from sim_bridge.world import load_world  # likewise (scipy.ndimage)

    run_dir = bag_path.parent if bag_path.is_dir() else bag_path.parent.parent
    world: Any = None
    trajectory: list[Point] = []
    info: dict[str, Any] = {}
    for folder in (bag_path if bag_path.is_dir() else bag_path.parent, run_dir):
        if world is None and (folder / WORLD_FILE).is_file():
            try:
                world = load_world(folder / WORLD_FILE)
            except Exception:  # a figure must not fail a replay: draw the graph alone
                world = None
        if not trajectory and (folder / RUN_FILE).is_file():
            try:
                run = read_run_file(folder / RUN_FILE, robot=robot)
                trajectory, info = list(run.trajectory), run.info
            except RunFileError:
                trajectory, info = [], {}
    return world, trajectory, info


def _run_name(bag_path: Path, info: dict[str, Any]) -> str:
    """The bag's folder name, or the run folder's for a `csom simulate` run's bag/."""
    folder = bag_path if bag_path.is_dir() else bag_path.parent
    return folder.parent.name if info and folder.name == info.get('bag') else folder.name


def replay_figure(som: ConstructiveSOM, bag_path: str | os.PathLike[str], *,
                  inputs: Mapping[str, str], pose_source: str, free_space_from: str) -> Figure:
    """The figure of a replay (module docstring); `inputs` maps each topic read to its channel."""
    bag = Path(bag_path)
    robots = bag_namespaces(sorted(inputs))  # a team bag's robot, by the topics it read
    world, trajectory, info = _simulated_run(bag, robots[0] if len(robots) == 1 else None)
    name = _run_name(bag, info) + (f' {robots[0]}' if len(robots) == 1 else '')
    mode = mode_text(pose_source=pose_source, victim_mode=som.params.victim_position_mode,
                     free_space_from=free_space_from)
    options = info.get('options') if isinstance(info.get('options'), dict) else None
    if options is not None:
        try:
            sensed = (f'seed {info.get("seed")}, ' + noise_text(
                gps_noise=float(options['gps_noise']), gps_model=str(options['gps_model']),
                gps_faults=str(options['gps_faults']), odometry=bool(options['odometry'])))
        except (KeyError, TypeError, ValueError):  # an older run.json: name what is known
            sensed = f'seed {info.get("seed")}'
        title = f'replay of {name} ({info.get("world", "?")} world, {sensed})\n{mode}'
    else:
        title = f'replay of bag {name} (recorded sensors)\n{mode}'
    raw: list[Point] = []
    channel = RAW_CHANNEL[pose_source]
    pose_topic = next((t for t, c in sorted(inputs.items()) if c == channel), None)
    if not trajectory and pose_topic is not None:
        try:
            raw = raw_trajectory(bag, pose_topic, channel, som.datum)
        except BagError:  # the replay said so already; the figure draws the map alone
            raw = []
    flagged = None
    if world is not None:
        # Here, not at the top: scipy.ndimage would add ~0.2 s to every replay
        from sim_bridge.ground_truth import GroundTruth

        flagged = walls_crossed(som, GroundTruth(world))
    return map_figure(som, world=world, trajectory=trajectory, raw_trajectory=raw,
                      raw_label=f'{RAW_LABELS[channel]} ({pose_topic})', through_walls=flagged,
                      title=title)


def save_replay_figure(path: str | os.PathLike[str], som: ConstructiveSOM,
                       bag_path: str | os.PathLike[str], **how: Any) -> None:
    """`csom replay`'s map.png: `replay_figure(som, bag_path, **how)` written to `path`."""
    save_figure(replay_figure(som, bag_path, **how), path)
