"""Pure functions from map state and ground truth to RViz markers, for either world.

As msg_defs.builders (a message namespace `T` first, every field by keyword, stamps in
integer nanoseconds, ValueError on an argument that would make an invalid message): the
map's nodes, edges and labels (`build_map_markers`, on csom/markers), the sim's ground truth
(`build_ground_truth_markers`, whose namespaces msg_defs.parsers reads back), and the one
Marker every other marker is made with (`build_marker`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, Final, NamedTuple

from msg_defs import contract
from msg_defs.builders import (
    build_header,
    build_point,
    build_quaternion,
    build_vector3,
    check_finite,
    yaw_to_quaternion,
)
from msg_defs.types import MessageTypes

__all__ = [
    'DARK_GREY',
    'EDGE_COLOUR',
    'ENTRANCE_COLOUR',
    'LIGHT_GREY',
    'OBSTACLE_COLOUR',
    'TEXT_COLOUR',
    'Box',
    'Colour',
    'VictimShape',
    'build_ground_truth_markers',
    'build_map_markers',
    'build_marker',
]


class Colour(NamedTuple):
    """An RGBA colour, components in [0, 1]."""

    r: float
    g: float
    b: float
    a: float = 1.0


LIGHT_GREY: Final = Colour(0.8, 0.8, 0.8)
"""Waypoints in the map and victims in the ground truth (the paper's light grey cylinders)."""
DARK_GREY: Final = Colour(0.25, 0.25, 0.25)
"""Victim nodes in the map."""
EDGE_COLOUR: Final = Colour(0.2, 0.45, 0.9, 0.9)
OBSTACLE_COLOUR: Final = Colour(0.55, 0.4, 0.3, 0.9)
ENTRANCE_COLOUR: Final = Colour(0.1, 0.8, 0.2, 0.9)
TEXT_COLOUR: Final = Colour(1.0, 1.0, 1.0)

# Marker namespaces; the ground-truth parser reads obstacles and victims back by these.
NS_OBSTACLES: Final = 'obstacles'
NS_VICTIMS: Final = 'victims'
NS_DECOYS: Final = 'decoys'
NS_ENTRANCE: Final = 'entrance'
NS_WAYPOINT_NODES: Final = 'csom_waypoints'
NS_VICTIM_NODES: Final = 'csom_victims'
NS_EDGES: Final = 'csom_edges'
NS_LABELS: Final = 'csom_labels'


class Box(NamedTuple):
    """An obstacle as the ground truth draws it: centre (m), full size (m), yaw (rad).

    `orientation` (quaternion x, y, z, w), when given, overrides `yaw` (tilted slabs).
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    orientation: tuple[float, float, float, float] | None = None


class VictimShape(NamedTuple):
    """A victim as the ground truth draws it: an upright cylinder at `center` (m)."""

    center: tuple[float, float, float]
    radius: float = 0.15
    height: float = 0.5


def _colour(T: MessageTypes, c: Colour) -> Any:
    """std_msgs/ColorRGBA of a Colour."""
    return T.ColorRGBA(r=float(c.r), g=float(c.g), b=float(c.b), a=float(c.a))


# -- markers ----------------------------------------------------------------------------------


def build_marker(
    T: MessageTypes,
    header: Any,
    *,
    ns: str,
    marker_id: int,
    marker_type: int,
    action: int | None = None,
    position: Sequence[float] = (0.0, 0.0, 0.0),
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    scale: Sequence[float] = (1.0, 1.0, 1.0),
    colour: Colour = LIGHT_GREY,
    points: Iterable[Sequence[float]] = (),
    colours: Iterable[Colour] = (),
    text: str = '',
) -> Any:
    """A Marker with every field given (the rosbags dataclasses have no defaults)."""
    return T.Marker(
        header=header,
        ns=ns,
        id=int(marker_id),
        type=int(marker_type),
        action=T.Marker.ADD if action is None else int(action),
        pose=T.Pose(position=build_point(T, position),
                    orientation=build_quaternion(T, orientation)),
        scale=build_vector3(T, scale),
        color=_colour(T, colour),
        lifetime=T.Duration(sec=0, nanosec=0),
        frame_locked=False,
        points=[build_point(T, p) for p in points],
        colors=[_colour(T, c) for c in colours],
        texture_resource='',
        texture=T.CompressedImage(
            header=T.Header(stamp=T.Time(sec=0, nanosec=0), frame_id=''),
            format='',
            data=T.uint8_array(b''),
        ),
        uv_coordinates=[],
        text=text,
        mesh_resource='',
        mesh_file=T.MeshFile(filename='', data=T.uint8_array(b'')),
        mesh_use_embedded_materials=False,
    )


def _get(obj: Any, *names: str, default: Any = None) -> Any:
    for name in names:
        value = getattr(obj, name, None)
        if value is not None:
            return value
    return default


def _as_box(obstacle: Any) -> Box:
    if isinstance(obstacle, Box):
        return obstacle
    center = _get(obstacle, 'center', 'position')
    size = _get(obstacle, 'size', 'extent')
    if center is None or size is None:
        # A plain tuple: (center, size[, yaw[, orientation]]).
        return Box(*obstacle)
    return Box(
        tuple(center),
        tuple(size),
        float(_get(obstacle, 'yaw', default=0.0)),
        _get(obstacle, 'orientation'),
    )


def _as_victim(victim: Any) -> VictimShape:
    if isinstance(victim, VictimShape):
        return victim
    center = _get(victim, 'center', 'position')
    if center is None:
        return VictimShape(tuple(victim))  # a plain (x, y, z)
    return VictimShape(
        tuple(center),
        float(_get(victim, 'radius', default=0.15)),
        float(_get(victim, 'height', default=0.5)),
    )


def build_ground_truth_markers(
    T: MessageTypes,
    stamp_ns: int,
    obstacles: Iterable[Any],
    victims: Iterable[Any],
    entrance: Sequence[float] = (0.0, 0.0, 0.0),
    frame_id: str = contract.MAP_FRAME,
    *,
    decoys: Iterable[Box | VictimShape] = (),
) -> Any:
    """visualization_msgs/MarkerArray of the sim's ground truth (for RViz and the evaluator).

    Obstacles: `Box` or anything with `center`/`position`, `size` and optional `yaw` /
    `orientation`, or a plain (center, size[, yaw]) tuple -> CUBE markers in ns 'obstacles'
    (ids 0..). Victims: `VictimShape`, anything with `center`/`position` and optional
    `radius`, `height`, or a plain (x, y, z) -> light grey CYLINDER markers in ns 'victims'
    (ids 0.., in the given order). Decoys (person-coloured debris): a `Box` is a CUBE, a
    `VictimShape` an upright CYLINDER, light grey like the victims, in ns 'decoys' (ids 0..).
    Entrance: a flat green CYLINDER in ns 'entrance'.
    `msg_defs.parsers.parse_ground_truth_markers` reads these back.
    """
    header = build_header(T, stamp_ns, frame_id)
    markers = []
    for i, raw in enumerate(obstacles):
        box = _as_box(raw)
        check_finite(f'obstacle {i}', *box.center, *box.size, box.yaw)
        q = box.orientation if box.orientation is not None else yaw_to_quaternion(box.yaw)
        markers.append(
            build_marker(
                T,
                header,
                ns=NS_OBSTACLES,
                marker_id=i,
                marker_type=T.Marker.CUBE,
                position=box.center,
                orientation=q,
                scale=box.size,
                colour=OBSTACLE_COLOUR,
            )
        )
    for i, raw in enumerate(victims):
        victim = _as_victim(raw)
        check_finite(f'victim {i}', *victim.center, victim.radius, victim.height)
        d = 2.0 * victim.radius
        markers.append(
            build_marker(
                T,
                header,
                ns=NS_VICTIMS,
                marker_id=i,
                marker_type=T.Marker.CYLINDER,
                position=victim.center,
                scale=(d, d, victim.height),
                colour=LIGHT_GREY,
            )
        )
    for i, decoy in enumerate(decoys):
        markers.append(_decoy_marker(T, header, i, decoy))
    check_finite('entrance', *entrance)
    markers.append(
        build_marker(
            T,
            header,
            ns=NS_ENTRANCE,
            marker_id=0,
            marker_type=T.Marker.CYLINDER,
            position=entrance,
            scale=(0.3, 0.3, 0.01),
            colour=ENTRANCE_COLOUR,
        )
    )
    return T.MarkerArray(markers=markers)


def _decoy_marker(T: MessageTypes, header: Any, i: int, decoy: Box | VictimShape) -> Any:
    """One decoy of the ground truth: a light grey CUBE or CYLINDER in ns 'decoys'."""
    if isinstance(decoy, VictimShape):
        check_finite(f'decoy {i}', *decoy.center, decoy.radius, decoy.height)
        d = 2.0 * decoy.radius
        return build_marker(T, header, ns=NS_DECOYS, marker_id=i,
                            marker_type=T.Marker.CYLINDER, position=decoy.center,
                            scale=(d, d, decoy.height), colour=LIGHT_GREY)
    check_finite(f'decoy {i}', *decoy.center, *decoy.size, decoy.yaw)
    q = decoy.orientation if decoy.orientation is not None else yaw_to_quaternion(decoy.yaw)
    return build_marker(T, header, ns=NS_DECOYS, marker_id=i, marker_type=T.Marker.CUBE,
                        position=decoy.center, orientation=q, scale=decoy.size,
                        colour=LIGHT_GREY)


def _kind_name(kind: Any) -> str:
    return str(getattr(kind, 'value', kind)).lower()


def build_map_markers(
    T: MessageTypes,
    stamp_ns: int,
    nodes: Iterable[Any],
    edges: Iterable[Any],
    *,
    frame_id: str = contract.MAP_FRAME,
    waypoint_scale: float = 0.08,
    victim_scale: float = 0.2,
    edge_width: float = 0.02,
) -> Any:
    """visualization_msgs/MarkerArray of the CSOM map, for `csom/markers`.

    `nodes`: objects with `id`, `kind` (NodeClass or 'waypoint'/'victim'), `position`,
    `hits`, `confidence`, `fixed`; `edges`: objects with `a`, `b` (node ids), `evidence`.
    The first marker is DELETEALL, so nodes removed since the last message disappear; then
    one marker per node (waypoints light grey, victims dark grey; variable = SPHERE, fixed =
    CUBE; marker id = node id, ns 'csom_waypoints' / 'csom_victims'), all edges as one
    LINE_LIST (ns 'csom_edges', omitted when there are none; per-vertex colours, more
    opaque with more evidence), and a TEXT_VIEW_FACING label
    per victim: 'victim <id>', its average confidence and hits (ns 'csom_labels').
    """
    header = build_header(T, stamp_ns, frame_id)
    markers = [
        build_marker(
            T,
            header,
            ns='',
            marker_id=0,
            marker_type=T.Marker.SPHERE,
            action=T.Marker.DELETEALL,
        )
    ]
    positions: dict[Any, tuple[float, float, float]] = {}
    labels = []
    for node in nodes:
        p = node.position
        pos = (float(p[0]), float(p[1]), float(p[2]))
        check_finite(f'node {node.id} position', *pos)
        positions[node.id] = pos
        victim = _kind_name(node.kind) == 'victim'
        size = victim_scale if victim else waypoint_scale
        markers.append(
            build_marker(
                T,
                header,
                ns=NS_VICTIM_NODES if victim else NS_WAYPOINT_NODES,
                marker_id=int(node.id),
                marker_type=T.Marker.CUBE if node.fixed else T.Marker.SPHERE,
                position=pos,
                scale=(size, size, size),
                colour=DARK_GREY if victim else LIGHT_GREY,
            )
        )
        if victim:
            labels.append(
                build_marker(
                    T,
                    header,
                    ns=NS_LABELS,
                    marker_id=int(node.id),
                    marker_type=T.Marker.TEXT_VIEW_FACING,
                    position=(pos[0], pos[1], pos[2] + victim_scale + 0.1),
                    scale=(0.0, 0.0, 0.12),
                    colour=TEXT_COLOUR,
                    text=f'victim {node.id}\nconf {float(node.confidence):.2f} '
                    f'hits {int(node.hits)}',
                )
            )
    segment_points: list[tuple[float, float, float]] = []
    segment_colours: list[Colour] = []
    for edge in edges:
        a = positions.get(edge.a)
        b = positions.get(edge.b)
        if a is None or b is None:
            raise ValueError(f'edge ({edge.a}, {edge.b}) names a node that is not in the map')
        segment_points.extend((a, b))
        # More evidence, more opaque: an edge seen once is drawn faint.
        alpha = min(1.0, 0.25 + 0.15 * max(0, int(edge.evidence)))
        colour = EDGE_COLOUR._replace(a=alpha)
        segment_colours.extend((colour, colour))
    if segment_points:
        markers.append(
            build_marker(
                T,
                header,
                ns=NS_EDGES,
                marker_id=0,
                marker_type=T.Marker.LINE_LIST,
                scale=(edge_width, 0.0, 0.0),
                colour=EDGE_COLOUR,
                points=segment_points,
                colours=segment_colours,
            )
        )
    markers.extend(labels)
    return T.MarkerArray(markers=markers)
