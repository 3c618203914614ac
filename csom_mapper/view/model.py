"""What the browser view shows, as JSON-ready dicts, and the store the ROS side fills.

The page draws four things, each from its own source: the map (the typed csom/map/graph with
the victims' support and routes from csom/map/get_victims, turned into nodes, edges and the
victim list by `graph_view`; or csom/get_graph's map-file dict, by `map_view`), the sim's
ground truth (sim/ground_truth, `ground_truth_view`), the pose estimate and its trail
(csom/pose) and the mapper's status (/diagnostics: map size, and message rates per input
from the `received.*` counts, `DiagnosticRates`). `ViewStore` holds the latest of each under
a lock, because the ROS thread writes and the web server's thread reads; a change bumps a
version and calls the listeners, so every open tab is told at once.

A command from the page is tried first on a copy of the latest map (`ViewStore.try_command`),
as `csom victim` does: an id that is no victim, a waypoint or a merged node is refused with
the core's one-line reason, a repeat changes nothing and sends nothing.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, Final, NamedTuple

from csom_mapper.core.errors import VictimError
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.victims import COMMANDS, VictimState, command_applied
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import som_from_dict
from msg_defs.markers import Box, VictimShape
from msg_defs.parsers import GroundTruth
from msg_defs.typed_map import GraphData, VictimExtra

__all__ = ['TRAIL_MAX', 'TRAIL_STEP_M', 'BackendError', 'CommandCheck', 'DiagnosticRates',
           'RefusedError', 'TeamTrails',
           'ViewStore', 'graph_view', 'ground_truth_view', 'map_view', 'team_links']

TRAIL_STEP_M: Final = 0.05  # a pose this close to the trail's last point adds no point
TRAIL_MAX: Final = 20_000  # points kept; beyond, the older half goes (a new trail epoch)
_ROUND: Final = 3  # mm: what the page needs of a position, and what keeps the JSON small


class BackendError(RuntimeError):
    """The mapper did not answer, or did not apply a command, in time (one line, for the page)."""


class RefusedError(BackendError):
    """The mapper refused a command (csom/map/set_victim_state), with its reason."""


def _rounded(v: float) -> float:
    """A coordinate at the precision the page gets (_ROUND decimals)."""
    return round(float(v), _ROUND)


def map_view(som: ConstructiveSOM) -> dict[str, Any]:
    """The map as the page draws it: nodes [id, 'w'|'v', x, y, fixed], edges [a, b, trusted],
    every victim node with its state, confidence, support and route from the entrance."""
    trusted = {(e.a, e.b) for e in som.trusted_edges()}
    nodes = [[n.id, 'w' if n.kind is NodeClass.WAYPOINT else 'v', _rounded(n.position[0]),
              _rounded(n.position[1]), n.fixed] for n in som.nodes]
    edges = [[e.a, e.b, (e.a, e.b) in trusted] for e in som.edges]
    victims = []
    for record in som.victims:
        node = som.node(record.id)
        shown = som.is_shown(record.id)
        route = som.route_to_victim(record.id) if shown else None
        victims.append({
            'id': record.id, 'state': record.state.value, 'shown': shown,
            'merged_into': record.merged_into, 'x': _rounded(node.position[0]),
            'y': _rounded(node.position[1]), 'confidence': round(node.confidence, 3),
            'support': round(record.support, 3), 'hits': node.hits, 'route': route,
            'route_m': None if route is None else round(som.route_length(route), 2)})
    stats = som.stats
    return {'frame': som.frame, 'datum': None if som.datum is None else list(som.datum),
            'nodes': nodes, 'edges': edges, 'victims': victims,
            'counts': {k: stats[k] for k in ('nodes', 'waypoints', 'victims', 'edges',
                                              'trusted_edges', 'shown_victims')}}


def graph_view(graph: GraphData, extras: Mapping[int, VictimExtra]) -> dict[str, Any]:
    """`map_view`'s dict from the typed graph and the reported victims' support and routes
    (csom/map/get_victims). The graph has no victim records, so a victim not reported has
    support None and merged_into None (a merged node shows as its state)."""
    nodes = [[i, 'w' if kind is NodeClass.WAYPOINT else 'v', _rounded(x), _rounded(y), fixed]
             for i, kind, x, y, fixed, _hits, _conf, _state in graph.nodes]
    edges = [[a, b, trusted] for a, b, trusted in graph.edges]
    victims = []
    for i, kind, x, y, _fixed, hits, conf, state in graph.nodes:
        if kind is not NodeClass.VICTIM or state is None:
            continue
        extra = extras.get(i)
        victims.append({
            'id': i, 'state': state.value, 'shown': extra is not None, 'merged_into': None,
            'x': _rounded(x), 'y': _rounded(y), 'confidence': round(conf, 3),
            'support': None if extra is None else round(extra.support, 3), 'hits': hits,
            'route': None if extra is None else extra.route,
            'route_m': None if extra is None or extra.route_length is None
            else round(extra.route_length, 2)})
    n_victims = sum(1 for n in graph.nodes if n[1] is NodeClass.VICTIM)
    # the core counts the victims in play: not discarded, not merged (which the graph omits)
    live = sum(1 for n in graph.nodes if n[1] is NodeClass.VICTIM
               and n[7] is not VictimState.DISCARDED)
    counts = {'nodes': len(nodes), 'waypoints': len(nodes) - n_victims, 'victims': live,
              'edges': len(edges), 'trusted_edges': sum(1 for e in edges if e[2]),
              'shown_victims': sum(1 for v in victims if v['shown'])}
    return {'frame': graph.frame, 'datum': None if graph.datum is None else list(graph.datum),
            'nodes': nodes, 'edges': edges, 'victims': victims, 'counts': counts}


def _corners(box: Box) -> list[list[float]]:
    """The ground-plane footprint of a box: its four corners (the yaw only; a tilted slab's
    footprint is drawn at its full size, a little larger than it is)."""
    (cx, cy, _), (sx, sy, _) = box.center, box.size
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    return [[_rounded(cx + c * dx - s * dy), _rounded(cy + s * dx + c * dy)]
            for dx, dy in ((-sx / 2, -sy / 2), (sx / 2, -sy / 2), (sx / 2, sy / 2),
                           (-sx / 2, sy / 2))]


def _shape(shape: Box | VictimShape) -> dict[str, Any]:
    if isinstance(shape, VictimShape):
        return {'circle': [_rounded(shape.center[0]), _rounded(shape.center[1]),
                           _rounded(shape.radius)]}
    return {'polygon': _corners(shape)}


def ground_truth_view(truth: GroundTruth) -> dict[str, Any]:
    """The sim's ground truth as the page draws it: obstacle footprints, victims and decoys,
    the entrance."""
    return {'obstacles': [_corners(b) for b in truth.obstacles],
            'victims': [[_rounded(v.center[0]), _rounded(v.center[1]), _rounded(v.radius)]
                        for v in truth.victims],
            'decoys': [_shape(d) for d in truth.decoys],
            'entrance': [_rounded(truth.entrance[0]), _rounded(truth.entrance[1])]}


class DiagnosticRates:
    """Message rates per input from the mapper's successive `received.<channel>` counts, over
    the view's own clock (wall seconds: under sim time at 8x a rate is 8 times the sim's)."""

    def __init__(self) -> None:
        self._last: tuple[float, dict[str, int]] | None = None
        self.rates: dict[str, float] = {}

    def update(self, values: Mapping[str, str], now: float) -> dict[str, float]:
        """Take one status's values at time `now` (s); the rates since the previous one."""
        counts = {k.removeprefix('received.'): _int(v) for k, v in values.items()
                  if k.startswith('received.')}
        last = self._last
        if last is not None and now > last[0]:
            dt = now - last[0]
            self.rates = {k: round(max(0, n - last[1].get(k, 0)) / dt, 1)
                          for k, n in sorted(counts.items())}
        self._last = (now, counts)
        return dict(self.rates)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        return 0


def team_links(values: Mapping[str, str]) -> dict[str, dict[str, Any]]:
    """Each robot's link as the base's /diagnostics reports it (team_node's
    `robot.<name>.link`, `.silent_s`, `.nodes`): {robot: {'link', 'silent_s', 'nodes'}}, in
    the base's order; {} for a mapper's status (no robots)."""
    out: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        if not (key.startswith('robot.') and key.endswith('.link')):
            continue
        robot = key[len('robot.'):-len('.link')]
        silent = values.get(f'robot.{robot}.silent_s', '')
        try:
            silent_s: float | None = round(float(silent), 1)
        except ValueError:
            silent_s = None  # never heard
        out[robot] = {'link': value, 'silent_s': silent_s,
                      'nodes': _int(values.get(f'robot.{robot}.nodes', '0'))}
    return out


class _Trail:
    """One robot's position and trail (points TRAIL_STEP_M apart, a new epoch when time went
    back or the oldest half went)."""

    def __init__(self) -> None:
        self.pose: dict[str, float] | None = None
        self.points: list[list[float]] = []
        self.epoch = 0

    def add(self, x: float, y: float, yaw: float, stamp: float, trail_max: int) -> None:
        """A pose at `stamp`; the trail grows once the robot moved TRAIL_STEP_M."""
        last = self.pose
        if last is not None and stamp < last['stamp']:
            self.points, self.epoch = [], self.epoch + 1
        self.pose = {'x': _rounded(x), 'y': _rounded(y), 'yaw': round(yaw, 3), 'stamp': stamp}
        tail = self.points[-1] if self.points else None
        if tail is None or math.hypot(x - tail[0], y - tail[1]) >= TRAIL_STEP_M:
            self.points.append([_rounded(x), _rounded(y)])
            if len(self.points) > trail_max:
                self.points = self.points[len(self.points) // 2:]
                self.epoch += 1

    def since(self, sent: tuple[int, int] | None) -> dict[str, Any]:
        """The trail from `sent` = (epoch, points) a tab has; all of it for a new epoch."""
        start = sent[1] if sent is not None and sent[0] == self.epoch else 0
        start = min(start, len(self.points))
        return {'epoch': self.epoch, 'from': start, 'points': self.points[start:]}


#: What a tab has of each team robot's trail: robot -> (epoch, points).
TeamTrails = dict[str, tuple[int, int]]


class CommandCheck(NamedTuple):
    """What trying a command on the map's copy said: whether it changes anything, and the
    state the node is in before."""

    changes: bool
    before: str


class ViewStore:
    """The latest map, ground truth, pose trail and status; thread-safe; versioned."""

    def __init__(self, *, trail_max: int = TRAIL_MAX) -> None:
        self._lock = threading.Lock()
        self._listeners: list[Callable[[], None]] = []
        self._trail_max = trail_max
        self.graph: dict[str, Any] | None = None
        self.graph_at: float | None = None  # monotonic time of the last graph received
        self.map_version = 0
        self._map_json: dict[str, Any] | None = None
        self.live_version = 0
        self.truth: dict[str, Any] | None = None
        self.pose: dict[str, float] | None = None
        self.trail: list[list[float]] = []
        self.trail_epoch = 0
        self.status: dict[str, Any] = {}
        self._rates = DiagnosticRates()
        self.source: dict[str, Any] = {}
        # a base's team (team_node): each robot's link and its position as the base knows it
        self.links: dict[str, dict[str, Any]] = {}
        self._robots: dict[str, _Trail] = {}

    # -------------------------------------------------------------- listeners

    def listen(self, callback: Callable[[], None]) -> None:
        """Call `callback()` (from the writer's thread) after every change."""
        with self._lock:
            self._listeners.append(callback)

    def _changed(self) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for callback in listeners:
            callback()

    # ---------------------------------------------------------------- writers

    def set_graph(self, graph: dict[str, Any]) -> None:
        """A map from csom/get_graph; a map equal to the last one changes nothing.
        MapFileError for a dict that is no map file."""
        with self._lock:
            same = graph == self.graph
            if same:
                self.graph_at = time.monotonic()
        if same:
            return
        view = map_view(som_from_dict(graph, source='csom/get_graph'))
        with self._lock:
            self.graph, self._map_json = graph, view
            self.graph_at = time.monotonic()
            self.map_version += 1
        self._changed()

    def set_typed_graph(self, view: dict[str, Any]) -> None:
        """The map as `graph_view` made it from csom/map/graph; one equal to the last changes
        nothing. Commands are then checked on it (`try_command`), not on a map's copy."""
        with self._lock:
            self.graph_at = time.monotonic()
            if view == self._map_json:
                return
            self.graph, self._map_json = None, view
            self.map_version += 1
        self._changed()

    def mapper_heard(self) -> None:
        """The mapper is there (its /diagnostics): following the graph topic, a map that
        stands still brings no message, and the page must not call the mapper silent."""
        with self._lock:
            self.graph_at = time.monotonic()

    def set_ground_truth(self, truth: GroundTruth) -> None:
        """The sim's ground truth (it publishes it once, transient local)."""
        with self._lock:
            self.truth = ground_truth_view(truth)
            self.map_version += 1
        self._changed()

    def set_pose(self, x: float, y: float, yaw: float, stamp: float) -> None:
        """The pose estimate; the trail grows by a point once the robot moved TRAIL_STEP_M,
        and starts again when time went back (a restarted sim or a reset map)."""
        with self._lock:
            last = self.pose
            if last is not None and stamp < last['stamp']:
                self.trail, self.trail_epoch = [], self.trail_epoch + 1
            self.pose = {'x': _rounded(x), 'y': _rounded(y), 'yaw': round(yaw, 3), 'stamp': stamp}
            tail = self.trail[-1] if self.trail else None
            if tail is None or math.hypot(x - tail[0], y - tail[1]) >= TRAIL_STEP_M:
                self.trail.append([_rounded(x), _rounded(y)])
                if len(self.trail) > self._trail_max:
                    self.trail = self.trail[len(self.trail) // 2:]
                    self.trail_epoch += 1
            self.live_version += 1
        self._changed()

    def set_diagnostics(self, level: str, message: str, values: Mapping[str, str],
                        now: float) -> None:
        """The mapper's status on /diagnostics at `now` (monotonic s)."""
        rates = self._rates.update(values, now)
        keys = ('nodes', 'waypoints', 'victims', 'edges', 'trusted_edges')
        # a base's status counts no waypoints: the page then counts the map it draws
        size = {k: _int(values[k]) for k in keys} if all(k in values for k in keys) else {}
        rejected = sum(_int(v) for k, v in values.items() if k.startswith('rejected.'))
        lost = sum(_int(v) for k, v in values.items() if k.startswith('lost.'))
        with self._lock:
            self.status = {'level': level, 'message': message, 'size': size, 'rates': rates,
                           'rejected': rejected, 'lost': lost, 'held': _int(values.get('held',
                                                                                      '0'))}
            self.live_version += 1
        self._changed()

    def set_team(self, links: Mapping[str, Mapping[str, Any]]) -> None:
        """The base's robots and their links (`team_links` of its /diagnostics)."""
        with self._lock:
            self.links = {r: dict(v) for r, v in links.items()}
            for robot in self.links:
                self._robots.setdefault(robot, _Trail())
            self.live_version += 1
        self._changed()

    def set_robot_position(self, robot: str, x: float, y: float, stamp: float) -> None:
        """A team robot's position in the team map's frame, as the base knows it."""
        with self._lock:
            self._robots.setdefault(robot, _Trail()).add(x, y, 0.0, stamp, self._trail_max)
            self.live_version += 1
        self._changed()

    # ---------------------------------------------------------------- readers

    def has_team(self) -> bool:
        """Whether the view is pointed at a team's base (its robots heard)."""
        with self._lock:
            return bool(self._robots)

    def team_message(self, sent: TeamTrails | None = None) -> tuple[dict[str, Any], TeamTrails]:
        """Each team robot (in the base's order, then as heard): its link, position and the
        trail points a tab lacks after `sent`; also what the tab has after it."""
        with self._lock:
            robots = list(self.links) + [r for r in self._robots if r not in self.links]
            out, after = [], {}
            for robot in robots:
                trail = self._robots.get(robot) or _Trail()
                link = self.links.get(robot, {'link': 'unknown', 'silent_s': None, 'nodes': 0})
                out.append({'robot': robot, **link,
                            'position': None if trail.pose is None else
                            {'x': trail.pose['x'], 'y': trail.pose['y']},
                            'trail': trail.since((sent or {}).get(robot))})
                after[robot] = (trail.epoch, len(trail.points))
            return {'type': 'team', 'version': self.live_version, 'robots': out}, after

    def versions(self) -> tuple[int, int]:
        """(map version, live version): what a tab compares with what it was sent."""
        with self._lock:
            return self.map_version, self.live_version

    def map_message(self) -> dict[str, Any]:
        """The map and the ground truth (None until heard), as one message to the page."""
        with self._lock:
            return {'type': 'map', 'version': self.map_version, 'map': self._map_json,
                    'truth': self.truth}

    def live_message(self, sent: tuple[int, int] | None = None) -> tuple[dict[str, Any],
                                                                         tuple[int, int]]:
        """Pose, trail and status; the trail from `sent` = (epoch, points) a tab already has,
        all of it for a new tab or a new epoch. Also returns what the tab has after it."""
        with self._lock:
            start = sent[1] if sent is not None and sent[0] == self.trail_epoch else 0
            start = min(start, len(self.trail))
            message = {'type': 'live', 'version': self.live_version, 'pose': self.pose,
                       'trail': {'epoch': self.trail_epoch, 'from': start,
                                 'points': self.trail[start:]},
                       'status': dict(self.status), 'mapper': self._mapper_state(),
                       'source': dict(self.source)}
            return message, (self.trail_epoch, len(self.trail))

    def _mapper_state(self) -> dict[str, Any]:
        age = None if self.graph_at is None else time.monotonic() - self.graph_at
        return {'answering': age is not None and age < 5.0,
                'last_answer_s': None if age is None else round(age, 1)}

    def snapshot(self) -> dict[str, Any]:
        """Everything at once (GET /api/state): the map message and the live one."""
        live, _ = self.live_message()
        team, _ = self.team_message()
        return {'map': self.map_message(), 'live': live, 'team': team}

    def som(self) -> ConstructiveSOM | None:
        """A copy of the latest map (None before the mapper answered)."""
        with self._lock:
            graph = self.graph
        if graph is None:
            return None
        try:
            return som_from_dict(graph, source='csom/get_graph')
        except MapFileError:
            return None

    def victim_state(self, node_id: int) -> str | None:
        """A victim node's state in the latest map (None: no map, or no such victim)."""
        with self._lock:
            view = self._map_json
        if view is None:
            return None
        return next((str(v['state']) for v in view['victims'] if v['id'] == node_id), None)

    def try_command(self, node_id: int, command: str) -> CommandCheck:
        """`command` tried on a copy of the latest map, as `csom victim` tries it. VictimError
        with the core's reason for a bad id or command; LookupError before any map."""
        if command not in COMMANDS:
            raise VictimError(f'unknown victim command {command!r} (use one of '
                              f'{", ".join(COMMANDS)})')
        som = self.som()
        if som is None:
            return self._try_on_view(node_id, command)
        changes = som.victim_command(node_id, command)
        before = self.victim_state(node_id)
        return CommandCheck(changes, before or '')

    def _try_on_view(self, node_id: int, command: str) -> CommandCheck:
        """The checks the typed graph allows (no victim records in it): no such node, a
        waypoint, a confirm or discard already applied. The mapper refuses the rest with
        the core's reason (a merged node)."""
        with self._lock:
            view = self._map_json
        if view is None:
            raise LookupError('no map from the mapper yet')
        if not any(n[0] == node_id for n in view['nodes']):
            raise VictimError(f'no node with id {node_id!r}')  # the core's words
        before = self.victim_state(node_id)
        if before is None:
            raise VictimError(f'node {node_id} is a waypoint, not a victim')
        state = VictimState(before)
        repeat = command != 'reset' and command_applied(state, command)
        return CommandCheck(not repeat, before)
