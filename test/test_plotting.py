"""Map figures: legend outside, entrance, victim ids, red flagged edges, frame axes, titles."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from matplotlib.collections import LineCollection

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation
from csom_mapper.core.som import ENTRANCE
from csom_mapper.formats.plotting import (
    GID_EDGES,
    GID_ENTRANCE,
    GID_RAW_PATH,
    GID_THROUGH_WALL,
    GID_TRUE_PATH,
    GID_VICTIM_ID,
    THROUGH_WALL,
    Panel,
    axis_labels,
    comparison_figure,
    map_figure,
    save_map_figure,
)
from sim_bridge.world import load_world

PATH = [(0.0, 0.1 * k) for k in range(1, 31)] + [(0.1 * k, 3.0) for k in range(1, 21)]


@pytest.fixture(scope='module')
def world() -> Any:
    """The paper world (walls, rubble, five victims)."""
    return load_world('paper')


def _som(frame: str = 'map') -> ConstructiveSOM:
    """A walk north then east from the entrance, two victims seen on the way."""
    som = ConstructiveSOM(CsomParams(), frame=frame)
    for k, (x, y) in enumerate(PATH):
        som.observe(Observation(kind=NodeClass.WAYPOINT, position=(x, y, 0.0), confidence=1.0,
                                stamp=0.5 * k))
        if k in (15, 45):
            som.observe(Observation(kind=NodeClass.VICTIM, position=(x + 0.4, y + 0.4, 0.0),
                                    confidence=0.9, stamp=0.5 * k))
    return som


def _by_gid(fig: Any, gid: str) -> list[Any]:
    return fig.findobj(lambda a: a.get_gid() == gid)


def _segments(collections: list[Any]) -> set[tuple[tuple[float, ...], ...]]:
    """Every drawn segment as a sorted pair of rounded end points."""
    out = set()
    for c in collections:
        for seg in c.get_segments():
            ends = sorted(tuple(round(float(v), 6) for v in p) for p in seg)
            out.add(tuple(ends))
    return out


def _pairs_as_segments(som: ConstructiveSOM,
                       pairs: list[tuple[int, int]]) -> set[tuple[tuple[float, ...], ...]]:
    pos = {n.id: n.position[:2] for n in som.nodes}
    return {tuple(sorted((tuple(round(float(v), 6) for v in pos[a]),
                          tuple(round(float(v), 6) for v in pos[b])))) for a, b in pairs}


def test_legend_lies_outside_the_map(world: Any) -> None:
    """The legend box of one panel does not overlap the axes it explains."""
    fig = map_figure(_som(), world=world, trajectory=PATH, title='run')
    fig.canvas.draw()
    (ax,) = fig.axes
    legend = ax.get_legend()
    assert legend is not None and len(legend.get_texts()) >= 5
    assert not legend.get_window_extent().overlaps(ax.get_window_extent())


def test_comparison_legend_and_title_clear_every_panel(world: Any) -> None:
    """Three panels: one legend below them, the title above their own titles, no overlap."""
    som = _som()
    panels = [Panel('(a) points\nsecond line', points=[(1.0, 1.0), (2.0, 2.0)]),
              Panel('(b) map\nmode\ncounts', som=som, through_walls=[]),
              Panel('(c) map\nmode\ncounts', som=som, through_walls=[(1, 2)])]
    fig = comparison_figure(panels, world=world, trajectory=PATH, title='the run: seed 7')
    fig.canvas.draw()
    assert len(fig.axes) == 3
    (legend,) = fig.legends
    title = fig.get_suptitle()
    assert title == 'the run: seed 7'
    title_box = fig._suptitle.get_window_extent()  # the suptitle artist (no public getter)
    for ax in fig.axes:
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())
        assert not legend.get_window_extent().overlaps(ax.xaxis.label.get_window_extent())
        assert not title_box.overlaps(ax.title.get_window_extent())
    labels = [t.get_text() for t in legend.get_texts()]
    assert len(labels) == len(set(labels)) and 'edge through a wall' in labels


def test_red_edges_are_exactly_the_flagged_ones(world: Any) -> None:
    """The red collection holds the flagged edges (either order), the grey ones the rest."""
    som = _som()
    edges = [(e.a, e.b) for e in som.edges]
    assert len(edges) >= 4
    flagged = [edges[1], edges[3][::-1]]
    fig = map_figure(som, world=world, through_walls=flagged)
    (red,) = _by_gid(fig, GID_THROUGH_WALL)
    assert isinstance(red, LineCollection)
    assert np.allclose(red.get_colors()[0][:3], [int(THROUGH_WALL[i:i + 2], 16) / 255
                                                 for i in (1, 3, 5)])
    want = _pairs_as_segments(som, [edges[1], edges[3]])
    assert _segments([red]) == want
    grey = _segments(_by_gid(fig, GID_EDGES))
    assert grey == _pairs_as_segments(som, edges) - want
    assert 'through walls: 2' in fig.axes[0].get_title()


def test_no_ground_truth_no_red_and_no_count() -> None:
    """Without flagged edges (no ground truth) nothing is red and the title claims nothing."""
    fig = map_figure(_som())
    assert _by_gid(fig, GID_THROUGH_WALL) == []
    assert 'through walls' not in fig.axes[0].get_title()


def test_flagging_a_pair_that_is_no_edge_is_an_error() -> None:
    """A flagged pair the map does not have is the caller's mistake, said at once."""
    with pytest.raises(ValueError, match='not edges of the map'):
        map_figure(_som(), through_walls=[(0, 9999)])


def test_entrance_and_victim_ids_as_the_console_names_them(world: Any) -> None:
    """A star on the entrance node; 'v<id>' beside every victim node, nothing else."""
    som = _som()
    fig = map_figure(som, world=world)
    (star,) = _by_gid(fig, GID_ENTRANCE)
    assert np.allclose(star.get_offsets(), [som.node(ENTRANCE).position[:2]])
    victims = {f'v{n.id}': n.position[:2] for n in som.nodes if n.kind is NodeClass.VICTIM}
    assert len(victims) == 2
    texts = _by_gid(fig, GID_VICTIM_ID)
    assert {t.get_text(): tuple(t.xy) for t in texts} == victims
    assert any(line.startswith(f'victim {sorted(victims)[0][1:]}:')
               for line in som.summary().splitlines())


def test_points_panel_marks_the_worlds_entrance(world: Any) -> None:
    """A panel without a graph (SOM) marks the world's entrance."""
    fig = comparison_figure([Panel('(a)', points=[(1.0, 1.0)])], world=world)
    (star,) = _by_gid(fig, GID_ENTRANCE)
    assert np.allclose(star.get_offsets(), [world.entrance])


@pytest.mark.parametrize(('frame', 'x', 'y'), [
    ('map', 'east (m, ENU, frame map)', 'north (m, ENU, frame map)'),
    ('odom', 'x (m, frame odom)', 'y (m, frame odom)'),
])
def test_axes_are_named_by_the_maps_frame(frame: str, x: str, y: str) -> None:
    """ENU east/north for 'map', the frame's own x/y otherwise (odometry maps)."""
    assert axis_labels(frame) == (x, y)
    (ax,) = map_figure(_som(frame)).axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == (x, y)


def test_title_names_the_run_over_the_counts() -> None:
    """The caller's title first, then nodes, waypoints, victims and edges."""
    som = _som()
    title = map_figure(som, title='replay of bag X\npose gps').axes[0].get_title()
    lines = title.splitlines()
    assert lines[:2] == ['replay of bag X', 'pose gps']
    assert lines[2].startswith(f'{len(som.nodes)} nodes ') and f'{len(som.edges)} edges' in lines[2]


def test_raw_trajectory_faint_beneath_the_map() -> None:
    """The raw path is drawn, fainter than the true one and under the edges."""
    raw = [(x + 0.05, y - 0.05) for x, y in PATH]
    fig = map_figure(_som(), trajectory=PATH, raw_trajectory=raw, raw_label='raw GPS fixes')
    (line,) = _by_gid(fig, GID_RAW_PATH)
    (true,) = _by_gid(fig, GID_TRUE_PATH)
    assert np.allclose(line.get_xydata(), raw)
    assert line.get_alpha() < true.get_alpha() and line.get_alpha() <= 0.5
    assert all(line.get_zorder() < c.get_zorder() for c in _by_gid(fig, GID_EDGES))
    assert 'raw GPS fixes' in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_save_writes_a_png(tmp_path: Any, world: Any) -> None:
    """save_map_figure writes a PNG file."""
    save_map_figure(tmp_path / 'm.png', _som(), world=world, title='t')
    assert (tmp_path / 'm.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
