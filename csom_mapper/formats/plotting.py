"""Figures of learned maps over the ground truth (like the paper's Fig. 3), ROS-free.

matplotlib (extra 'plot') is imported inside the functions with the non-interactive Agg
backend, so headless machines and `csom` commands that plot nothing never load it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn
    from matplotlib.axes import Axes

LIGHT_GREY = '#b0b0b0'   # waypoints, as in the paper and the RViz markers
DARK_GREY = '#404040'    # victims
WALL = '#8c5a3c'
RUBBLE = '#c89650'
TRUE_VICTIM = '#2a9d2a'


def _pyplot() -> Any:
    import matplotlib  # optional: the plot extra (module docstring)

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # optional too, and only after use('Agg')

    return plt


def draw_world(ax: Axes, world: Any) -> None:
    """Walls and rubble footprints (rotated rectangles) and true victims (green rings)."""
    from matplotlib.patches import Circle, Polygon  # optional: the plot extra

    for boxes, colour in ((world.walls, WALL), (world.rubble, RUBBLE)):
        for box in boxes:
            hx, hy = box.footprint_half_extents() if hasattr(box, 'footprint_half_extents') \
                else box.half_extents[:2]
            c, s = math.cos(box.yaw), math.sin(box.yaw)
            cx, cy = box.center[0], box.center[1]
            corners = [(cx + c * dx - s * dy, cy + s * dx + c * dy)
                       for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
            ax.add_patch(Polygon(corners, closed=True, color=colour, lw=0))
    for v in world.victims:
        ax.add_patch(Circle((v.x, v.y), max(v.radius, 0.12), fill=False, ec=TRUE_VICTIM, lw=2))
    ax.plot([], [], 'o', mfc='none', mec=TRUE_VICTIM, mew=2, label='true victim')


def draw_csom(ax: Axes, som: ConstructiveSOM, *, label: str = 'CSOM') -> None:
    """Edges (trusted solid, untrusted dotted), waypoints light grey, victims dark grey.

    Fixed nodes are squares, variable ones circles (as the RViz markers: cubes and spheres).
    """
    pos = {n.id: n.position for n in som.nodes}
    trusted = som.params.min_edge_evidence
    for e in som.edges:
        (ax_, ay), (bx, by) = pos[e.a][:2], pos[e.b][:2]
        ax.plot([ax_, bx], [ay, by], color='#6a6a6a', lw=0.8,
                ls='-' if e.evidence >= trusted else ':', zorder=2)
    for kind, colour, size in ((NodeClass.WAYPOINT, LIGHT_GREY, 18), (NodeClass.VICTIM, DARK_GREY,
                                                                        70)):
        for fixed, marker in ((False, 'o'), (True, 's')):
            pts = [n.position for n in som.nodes if n.kind is kind and n.fixed is fixed]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=size, c=colour,
                           marker=marker, edgecolors='black', linewidths=0.4, zorder=3,
                           label=f'{label} {kind.value}s{" (fixed)" if fixed else ""}')


def draw_points(ax: Axes, points: Sequence[Sequence[float]], *, label: str,
                colour: str = DARK_GREY, marker: str = 'o') -> None:
    """Victim nodes of a method without a graph (the SOM's neurons, GNG's nodes)."""
    if len(points):
        ax.scatter([p[0] for p in points], [p[1] for p in points], s=50, c=colour,
                   marker=marker, edgecolors='black', linewidths=0.4, zorder=3, label=label)


def draw_path(ax: Axes, path: Sequence[Sequence[float]], *, label: str = 'robot path') -> None:
    """The robot's true trajectory, thin and light."""
    if len(path):
        ax.plot([p[0] for p in path], [p[1] for p in path], color='#4a7fd0', lw=0.6,
                alpha=0.6, label=label, zorder=1)


def save_map_figure(path: str | os.PathLike[str], som: ConstructiveSOM, *, world: Any = None,
                    trajectory: Sequence[Sequence[float]] = (), title: str = '') -> None:
    """One panel: the learned graph over the ground truth when a world is given."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    try:
        if world is not None:
            draw_world(ax, world)
        draw_path(ax, trajectory)
        draw_csom(ax, som)
        _finish(ax, title or f'CSOM: {len(som.nodes)} nodes, {len(som.edges)} edges')
        fig.savefig(path, bbox_inches='tight')
    finally:
        plt.close(fig)


def save_comparison_figure(path: str | os.PathLike[str], *, world: Any,
                           som_neurons: Sequence[Sequence[float]], csom: ConstructiveSOM,
                           trajectory: Sequence[Sequence[float]] = (),
                           titles: tuple[str, str] = ('(a) SOM', '(b) CSOM')) -> None:
    """Two panels like the paper's Fig. 3: (a) the classical SOM, (b) the CSOM."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 6.5), dpi=100)
    try:
        for ax in (left, right):
            draw_world(ax, world)
            draw_path(ax, trajectory)
        draw_points(left, som_neurons, label='SOM neurons (victim nodes)')
        draw_csom(right, csom)
        _finish(left, titles[0])
        _finish(right, titles[1])
        fig.savefig(path, bbox_inches='tight')
    finally:
        plt.close(fig)


def save_sweep_figure(path: str | os.PathLike[str], *, levels: Sequence[float],
                      series: Mapping[str, Mapping[str, Sequence[float | None]]],
                      panels: Mapping[str, str], x_label: str, title: str = '',
                      columns: int = 4) -> None:
    """A sweep: one panel per key of `panels` (its value labels the y axis), in it one line
    per line name of `series` (line -> panel -> one value per level) against the levels,
    drawn in ascending order. A None value is left out; a line with no value in a panel is
    not drawn there (a metric that does not apply to that method).
    """
    # Inside the function, not at the top: matplotlib is the optional 'plot' extra, and a
    # sweep run with --no-figures (or a machine without it) must never import it.
    plt = _pyplot()
    order = sorted(range(len(levels)), key=lambda i: levels[i])
    rows = max(1, math.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), dpi=100,
                             squeeze=False)
    try:
        cells = list(axes.flat)
        for ax, (panel, y_label) in zip(cells, panels.items(), strict=False):
            drawn = 0
            for colour, (name, values) in enumerate(series.items()):
                points = [(levels[i], values[panel][i]) for i in order
                          if values[panel][i] is not None]
                if points:  # a line keeps its colour in every panel, drawn or not elsewhere
                    ax.plot([x for x, _ in points], [y for _, y in points], marker='o', ms=4,
                            lw=1.2, color=f'C{colour % 10}', label=name)
                    drawn += 1
            ax.set_title(panel, fontsize=10)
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


def _finish(ax: Axes, title: str) -> None:
    ax.set_aspect('equal')
    ax.autoscale_view()
    ax.set_xlabel('x (m, east)')
    ax.set_ylabel('y (m, north)')
    ax.set_title(title)
    ax.legend(loc='upper right', fontsize=7, framealpha=0.8)
