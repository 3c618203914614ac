"""Evaluation metrics at their boundaries (csom_mapper.evaluation.metrics): an edge exactly
THROUGH_WALL_M inside obstacles, and the components of a single node."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from csom_mapper.evaluation import THROUGH_WALL_M, components, edges_through_walls
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world import Box, Victim, WorldSpec

EDGE = ((0.0, 0.0), (1.0, 0.0))


def inside_exactly(length: float) -> Callable[[tuple[float, float], tuple[float, float]], float]:
    """An `inside_length` that says every segment lies `length` m inside obstacles."""
    def inside_length(a: tuple[float, float], b: tuple[float, float]) -> float:
        return length
    return inside_length


def test_an_edge_exactly_the_tolerance_inside_is_not_through_a_wall() -> None:
    """`more than` THROUGH_WALL_M (0.05 m) counts: exactly 0.05 m inside does not."""
    assert THROUGH_WALL_M == 0.05
    assert edges_through_walls([EDGE], inside_exactly(THROUGH_WALL_M)) == 0
    assert edges_through_walls([EDGE], inside_exactly(0.05), min_inside=0.05) == 0


def test_an_edge_just_beyond_the_tolerance_inside_is_through_a_wall() -> None:
    """The next float above THROUGH_WALL_M inside obstacles counts as through a wall."""
    beyond = math.nextafter(THROUGH_WALL_M, math.inf)
    assert edges_through_walls([EDGE], inside_exactly(beyond)) == 1
    assert edges_through_walls([EDGE, EDGE], inside_exactly(beyond)) == 2


@pytest.mark.parametrize(('end', 'through'), [(0.9999, 0), (1.0001, 1)])
def test_an_edge_ending_about_the_tolerance_inside_a_true_wall(end: float, through: int) -> None:
    """Ending 0.1 mm short of 0.05 m inside a 0.1 m wall (x in [0.95, 1.05]) is no crossing;
    0.1 mm past it is."""
    wall = Box((1.0, 0.0, 0.2), (0.05, 1.0, 0.2))
    world = WorldSpec(name='wall', bounds=(-2.0, -2.0, 3.0, 2.0), cell_size=1.0,
                      entrance=(0.0, 0.0), walls=(wall,), rubble=(),
                      victims=(Victim(0.0, -1.5),))
    gt = GroundTruth(world, resolution=0.05)
    segment = ((0.0, 0.0), (end, 0.0))
    assert gt.segment_inside_length(*segment) == pytest.approx(end - 0.95, abs=1e-9)
    assert edges_through_walls([segment], gt.segment_inside_length) == through


@pytest.mark.parametrize('edges', [[], [(0, 0)]])
def test_one_node_without_edges_is_one_component(edges: list[tuple[int, int]]) -> None:
    """A single node, with no edge (or only a loop on itself), is one component."""
    assert components(1, edges) == 1
