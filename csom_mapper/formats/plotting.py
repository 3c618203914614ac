"""Figures of learned maps over the ground truth (like the paper's Fig. 3), ROS-free.

A map figure answers what people ask of it:

- the legend sits outside the map (right of one panel, below several), never over a node;
- the entrance is a star (the map's entrance node; the world's on a panel without a graph);
- each victim node carries its id as the console prints it: 'v11' is "victim 11";
- edges the caller flags (through a wall, by the ground truth) are red; the rule is the
  caller's, since formats knows no ground truth (`csom_mapper.pipeline.figures`);
- the axes are named by the map's frame (`ConstructiveSOM.frame`): 'map' is local ENU
  (east, north), any other frame ('odom') is its own x and y;
- the true trajectory is blue, a raw one (the pose input as read from a bag) faint grey;
- the caller's title names the run (bag or seed, noise, mode), the panel's its counts.

Artists that tests and readers look for carry a gid (`GID_*`). Every figure is a
`matplotlib.figure.Figure` of its own (no pyplot state, Agg when saved); matplotlib (extra
'plot') is imported inside the functions, so `csom` commands that plot nothing never load it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final, NamedTuple

from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ENTRANCE, ConstructiveSOM

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

LIGHT_GREY = '#b0b0b0'   # waypoints, as in the paper and the RViz markers
DARK_GREY = '#404040'    # victims
EDGE_GREY = '#6a6a6a'
WALL = '#8c5a3c'
RUBBLE = '#c89650'
TRUE_VICTIM = '#2a9d2a'
DECOY = '#b03cb0'        # person-coloured debris: outlined, so a victim node on it shows
TRUE_PATH = '#4a7fd0'
RAW_PATH = '#7a7a7a'
THROUGH_WALL = '#d62020'
ENTRANCE_COLOUR = '#f0a000'

GID_EDGES: Final = 'edges'
GID_THROUGH_WALL: Final = 'edges-through-walls'
GID_ENTRANCE: Final = 'entrance'
GID_VICTIM_ID: Final = 'victim-id'
GID_TRUE_PATH: Final = 'true-trajectory'
GID_RAW_PATH: Final = 'raw-trajectory'

Pair = tuple[int, int]
Points = Sequence[Sequence[float]]


class Panel(NamedTuple):
    """One map of a figure: a CSOM graph, or points of a method without one (SOM neurons).

    `through_walls`: the edges (node id pairs) to draw red, None when no ground truth says;
    `frame` names the axes of a points panel (a CSOM panel uses the map's frame).
    """

    title: str
    som: ConstructiveSOM | None = None
    points: Points = ()
    points_label: str = 'SOM neurons (victim nodes)'
    through_walls: Collection[Pair] | None = None
    frame: str = 'map'


def axis_labels(frame: str) -> tuple[str, str]:
    """Axis names of a map in `frame`: east/north for ENU 'map', x/y in any other frame."""
    if frame == 'map':
        return 'east (m, ENU, frame map)', 'north (m, ENU, frame map)'
    return f'x (m, frame {frame})', f'y (m, frame {frame})'


def _new_figure(width: float, height: float) -> Figure:
    """A figure on an Agg canvas of its own: no pyplot state, a renderer to measure with."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # optional: the plot extra
    from matplotlib.figure import Figure  # optional too

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _footprint_corners(box: Any) -> list[tuple[float, float]]:
    """The four floor corners of a box-like shape (centre, yaw, footprint half extents)."""
    hx, hy = box.footprint_half_extents() if hasattr(box, 'footprint_half_extents') \
        else box.half_extents[:2]
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    cx, cy = box.center[0], box.center[1]
    return [(cx + c * dx - s * dy, cy + s * dx + c * dy)
            for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]


def draw_world(ax: Axes, world: Any) -> None:
    """Walls and rubble footprints (rotated rectangles), true victims (green rings) and
    decoys (purple outlines of their footprints, when the world has any)."""
    from matplotlib.patches import Circle, Polygon  # optional: the plot extra

    for boxes, colour in ((world.walls, WALL), (world.rubble, RUBBLE)):
        for box in boxes:
            ax.add_patch(Polygon(_footprint_corners(box), closed=True, color=colour, lw=0))
    for v in world.victims:
        ax.add_patch(Circle((v.x, v.y), max(v.radius, 0.12), fill=False, ec=TRUE_VICTIM, lw=2))
    ax.plot([], [], 'o', mfc='none', mec=TRUE_VICTIM, mew=2, label='true victim')
    decoys = getattr(world, 'decoys', ())
    for d in decoys:
        if d.shape == 'cylinder':
            ax.add_patch(Circle(d.center[:2], d.radius, fill=False, ec=DECOY, lw=1.5))
        else:
            ax.add_patch(Polygon(_footprint_corners(d), closed=True, fill=False, ec=DECOY,
                                 lw=1.5))
    if decoys:
        ax.plot([], [], 's', mfc='none', mec=DECOY, mew=1.5, label='decoy')


def _normalised(pairs: Collection[Pair], edges: Collection[Pair]) -> set[Pair]:
    """The flagged pairs as (low, high) ids; a pair that is no edge of the map is misuse."""
    out = {(min(a, b), max(a, b)) for a, b in pairs}
    unknown = sorted(out - set(edges))
    if unknown:
        raise ValueError(f'edges to flag are not edges of the map: {unknown[:5]}')
    return out


def draw_csom(ax: Axes, som: ConstructiveSOM, *, label: str = 'CSOM',
              through_walls: Collection[Pair] | None = None) -> None:
    """Edges (trusted solid, untrusted dotted, flagged red above the nodes, so a short one
    shows), waypoints light grey, victims dark grey with their ids, the entrance a star.

    Fixed nodes are squares, variable ones circles (as the RViz markers: cubes and spheres).
    """
    from matplotlib.collections import LineCollection  # optional: the plot extra
    from matplotlib.patheffects import withStroke  # optional too

    pos = {n.id: n.position[:2] for n in som.nodes}
    trusted = som.params.min_edge_evidence
    all_pairs = [(e.a, e.b) for e in som.edges]
    flagged = _normalised(through_walls or (), all_pairs)
    for solid, style in ((True, '-'), (False, ':')):
        segments = [(pos[e.a], pos[e.b]) for e in som.edges
                    if (e.evidence >= trusted) is solid and (e.a, e.b) not in flagged]
        if segments:
            ax.add_collection(LineCollection(segments, colors=EDGE_GREY, linewidths=0.8,
                                             linestyles=style, zorder=2, gid=GID_EDGES))
    if flagged:
        red = sorted(flagged)
        ax.add_collection(LineCollection(
            [(pos[a], pos[b]) for a, b in red], colors=THROUGH_WALL, linewidths=2.2, zorder=4,
            gid=GID_THROUGH_WALL, label='edge through a wall'))
    for kind, colour, size in ((NodeClass.WAYPOINT, LIGHT_GREY, 18),
                               (NodeClass.VICTIM, DARK_GREY, 70)):
        for fixed, marker in ((False, 'o'), (True, 's')):
            pts = [n.position for n in som.nodes if n.kind is kind and n.fixed is fixed]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=size, c=colour,
                           marker=marker, edgecolors='black', linewidths=0.4, zorder=3,
                           label=f'{label} {kind.value}s{" (fixed)" if fixed else ""}')
    halo = [withStroke(linewidth=2.0, foreground='white')]
    for n in som.nodes:
        if n.kind is NodeClass.VICTIM:
            ax.annotate(f'v{n.id}', n.position[:2], xytext=(4, 4), textcoords='offset points',
                        fontsize=7, color='black', zorder=6, path_effects=halo,
                        gid=GID_VICTIM_ID)
    draw_entrance(ax, pos[ENTRANCE])


def draw_entrance(ax: Axes, xy: Sequence[float]) -> None:
    """The entrance: an amber star above everything."""
    ax.scatter([xy[0]], [xy[1]], s=170, marker='*', c=ENTRANCE_COLOUR, edgecolors='black',
               linewidths=0.6, zorder=5, label='entrance', gid=GID_ENTRANCE)


def draw_points(ax: Axes, points: Points, *, label: str, colour: str = DARK_GREY,
                marker: str = 'o') -> None:
    """Victim nodes of a method without a graph (the SOM's neurons, GNG's nodes)."""
    if len(points):
        ax.scatter([p[0] for p in points], [p[1] for p in points], s=50, c=colour,
                   marker=marker, edgecolors='black', linewidths=0.4, zorder=3, label=label)


def draw_path(ax: Axes, path: Points, *, label: str = 'robot path (true)') -> None:
    """The robot's true trajectory, thin and light."""
    if len(path):
        ax.plot([p[0] for p in path], [p[1] for p in path], color=TRUE_PATH, lw=0.6,
                alpha=0.6, label=label, zorder=1, gid=GID_TRUE_PATH)


def draw_raw_path(ax: Axes, path: Points, *, label: str = 'raw trajectory') -> None:
    """A trajectory as the sensors gave it (GPS fixes, odometry): faint, beneath the map."""
    if len(path):
        ax.plot([p[0] for p in path], [p[1] for p in path], color=RAW_PATH, lw=1.4,
                alpha=0.45, label=label, zorder=1, gid=GID_RAW_PATH)


def _panel_counts(som: ConstructiveSOM, through_walls: Collection[Pair] | None) -> str:
    stats = som.stats
    text = (f'{stats["nodes"]} nodes ({stats["waypoints"]} waypoints, {stats["victims"]} '
            f'victims), {stats["edges"]} edges')
    if through_walls is not None:
        text += f', through walls: {len(through_walls)}'
    return text


def _finish(ax: Axes, title: str, frame: str) -> None:
    ax.set_aspect('equal')
    ax.autoscale_view()
    x_label, y_label = axis_labels(frame)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title, fontsize=9)


def _legend_entries(axes: Sequence[Axes]) -> tuple[list[Any], list[str]]:
    """Handles and labels of every panel, each label once, in order of appearance."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(text, handle)
    return list(seen.values()), list(seen)


def map_figure(som: ConstructiveSOM, *, world: Any = None, trajectory: Points = (),
               raw_trajectory: Points = (), raw_label: str = 'raw trajectory',
               through_walls: Collection[Pair] | None = None, title: str = '') -> Figure:
    """One panel: the learned graph, over the ground truth when a world is given, the true or
    raw trajectory beneath; the title is `title` (the run) over the map's counts."""
    fig = _new_figure(8.6, 6.6)
    ax = fig.subplots()
    if world is not None:
        draw_world(ax, world)
    draw_raw_path(ax, raw_trajectory, label=raw_label)
    draw_path(ax, trajectory)
    draw_csom(ax, som, through_walls=through_walls)
    counts = _panel_counts(som, through_walls)
    _finish(ax, f'{title}\n{counts}' if title else counts, som.frame)
    ax.legend(loc='upper left', bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    return fig


def comparison_figure(panels: Sequence[Panel], *, world: Any, trajectory: Points = (),
                      title: str = '') -> Figure:
    """Panels side by side like the paper's Fig. 3 (SOM, then the CSOM's modes), each over the
    ground truth and the true trajectory, one legend below them all."""
    fig = _new_figure(5.6 * len(panels), 6.4)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, panel in zip(axes, panels, strict=True):
        draw_world(ax, world)
        draw_path(ax, trajectory)
        if panel.som is not None:
            draw_csom(ax, panel.som, through_walls=panel.through_walls)
            text = f'{panel.title}\n{_panel_counts(panel.som, panel.through_walls)}'
            _finish(ax, text, panel.som.frame)
        else:
            draw_points(ax, panel.points, label=panel.points_label)
            draw_entrance(ax, world.entrance)
            _finish(ax, panel.title, panel.frame)
    _title_and_legend_around(fig, list(axes), title)
    return fig


def _title_and_legend_around(fig: Figure, axes: Sequence[Axes], title: str) -> None:
    """The title above every panel's own title, one legend below every panel's axis labels.

    Measured, not left to a layout engine: matplotlib's constrained layout lets a suptitle or
    an outside legend overlap equal-aspect panels. Saving with a tight box takes both in.
    """
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.1, top=0.9, wspace=0.18)
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # the Agg canvas
    boxes = [ax.get_tightbbox(renderer) for ax in axes]
    height = fig.bbox.height
    top = max(b.y1 for b in boxes if b is not None) / height
    bottom = min(b.y0 for b in boxes if b is not None) / height
    if title:
        fig.suptitle(title, fontsize=12, y=top + 0.012, va='bottom')
    handles, labels = _legend_entries(axes)
    fig.legend(handles, labels, loc='upper center', bbox_to_anchor=(0.5, bottom - 0.012),
               ncol=min(len(labels), 5), fontsize=8)


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> None:
    """Write the figure (its format from the suffix, PNG for .png)."""
    fig.savefig(path, bbox_inches='tight')


def save_map_figure(path: str | os.PathLike[str], som: ConstructiveSOM, *, world: Any = None,
                    trajectory: Points = (), raw_trajectory: Points = (),
                    raw_label: str = 'raw trajectory',
                    through_walls: Collection[Pair] | None = None, title: str = '') -> None:
    """`map_figure`, written to `path`."""
    save_figure(map_figure(som, world=world, trajectory=trajectory, raw_trajectory=raw_trajectory,
                           raw_label=raw_label, through_walls=through_walls, title=title), path)


def _pyplot() -> Any:
    import matplotlib  # optional: the plot extra (module docstring)

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # optional too, and only after use('Agg')

    return plt


def save_sweep_figure(path: str | os.PathLike[str], *, levels: Sequence[float | str],
                      series: Mapping[str, Mapping[str, Sequence[float | None]]],
                      panels: Mapping[str, str], x_label: str, title: str = '',
                      columns: int = 4) -> None:
    """A sweep: one panel per key of `panels` (its value labels the y axis), in it one line
    per line name of `series` (line -> panel -> one value per level) against the levels,
    drawn in ascending order (names, a preset's levels, at even steps in the order given). A
    None value is left out; a line with no value in a panel is not drawn there (a metric
    that does not apply to that method).
    """
    # Inside the function, not at the top: matplotlib is the optional 'plot' extra, and a
    # sweep run with --no-figures (or a machine without it) must never import it.
    plt = _pyplot()
    named = any(isinstance(level, str) for level in levels)
    xs: list[float] = ([float(i) for i in range(len(levels))] if named
                       else [float(level) for level in levels])
    order = sorted(range(len(levels)), key=lambda i: xs[i])
    rows = max(1, math.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), dpi=100,
                             squeeze=False)
    try:
        cells = list(axes.flat)
        for ax, (panel, y_label) in zip(cells, panels.items(), strict=False):
            drawn = 0
            for colour, (name, values) in enumerate(series.items()):
                points = [(xs[i], values[panel][i]) for i in order
                          if values[panel][i] is not None]
                if points:  # a line keeps its colour in every panel, drawn or not elsewhere
                    ax.plot([x for x, _ in points], [y for _, y in points], marker='o', ms=4,
                            lw=1.2, color=f'C{colour % 10}', label=name)
                    drawn += 1
            ax.set_title(panel, fontsize=10)
            if named:
                ax.set_xticks(xs, [str(level) for level in levels])
            ax.set_xlabel(x_label)
            ax.set_ylabel(y_label)
            ax.grid(alpha=0.3)
            if drawn:
                ax.legend(fontsize=7, framealpha=0.8)
            else:
                ax.text(0.5, 0.5, 'not defined at any level', ha='center', va='center',
                        transform=ax.transAxes, fontsize=8, color='grey')
        for ax in cells[len(panels):]:
            ax.set_visible(False)
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path, bbox_inches='tight')
    finally:
        plt.close(fig)


def save_series_figure(path: str | os.PathLike[str], *, times: Sequence[float],
                       series: Mapping[str, Sequence[float]], x_label: str, y_label: str,
                       title: str = '') -> None:
    """Values over time: one line per name of `series` (one value per time of `times`), the
    names in the legend, in the order given (`csom eval`'s explored_fraction.png)."""
    plt = _pyplot()  # matplotlib is the optional 'plot' extra: imported only here
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=100)
    try:
        for colour, (name, values) in enumerate(series.items()):
            if len(values) != len(times):
                raise ValueError(f'series {name!r} has {len(values)} values for '
                                 f'{len(times)} times')
            ax.plot(list(times), list(values), lw=1.5, color=f'C{colour % 10}', label=name)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=8, framealpha=0.8, loc='lower right')
        if title:
            ax.set_title(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(path, bbox_inches='tight')
    finally:
        plt.close(fig)
