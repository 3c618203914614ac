"""Routes for the plan_to_victim service, ROS-free: which nodes, or why there is none."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from csom_mapper.core.checks import MAX_COORDINATE
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM


class Plan(NamedTuple):
    """Node ids from start to victim (empty when there is no route) and why, in words."""

    node_ids: list[int]
    reason: str


def plan_to_victim(som: ConstructiveSOM, *, start: Sequence[float] | None = None,
                   goal: Sequence[float] | None = None, tolerance: float = 0.0) -> Plan:
    """Route over trusted edges from the entrance (or the waypoint nearest `start`) to a victim.

    goal None: the victim with the shortest route. goal given: the victim node nearest to the
    goal position, which must lie within `tolerance` metres when tolerance > 0. A start or
    goal that is no map position (beyond MAX_COORDINATE: a service request of 1e308 m)
    gives an empty plan saying so.
    """
    for what, point in (('start', start), ('goal', goal)):
        problem = None if point is None else _not_a_position(what, point)
        if problem:
            return Plan([], problem)
    victims = [n for n in som.nodes if n.kind is NodeClass.VICTIM]
    if not victims:
        return Plan([], 'the map has no victim yet')
    victim_id = None
    if goal is not None:
        target = som.nearest(NodeClass.VICTIM, goal)
        assert target is not None
        dist = math.dist(target.position, tuple(float(v) for v in goal))
        if tolerance > 0.0 and dist > tolerance:
            return Plan([], f'no victim within {tolerance:g} m of the goal '
                            f'(nearest: victim {target.id}, {dist:.2f} m away)')
        victim_id = target.id
    path = som.route_to_victim(victim_id, start)
    if path is None:
        which = 'any victim' if victim_id is None else f'victim {victim_id}'
        origin = 'the entrance' if start is None else 'the waypoint nearest the start'
        return Plan([], f'no trusted route from {origin} to {which} '
                        f'(edges need {som.params.min_edge_evidence} pieces of evidence)')
    return Plan(path, f'route of {len(path)} nodes, {som.route_length(path):.2f} m')


def _not_a_position(what: str, point: Sequence[float]) -> str | None:
    """Why `point` is no map position, or None when it is one."""
    try:
        xyz = tuple(float(v) for v in point)
    except (TypeError, ValueError, OverflowError):
        return f'{what} must be 3 numbers, got {point!r}'
    if len(xyz) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in xyz):
        return f'{what} must be 3 finite numbers within {MAX_COORDINATE:g} m, got {xyz}'
    return None
