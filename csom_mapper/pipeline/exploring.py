"""The frontier loop in one process: a simulation whose robot drives to the goals of the map
it is building (`csom simulate --controller frontier`, `csom eval --controller frontier`).

`exploring_simulation` gives a Simulation driven by a FrontierExplorer
(sim_bridge.controllers) that asks a `MapGoals` where the robot is and where to go. The
caller hands `MapGoals.feed` every frame's contract messages (msg_defs.sim_messages, the ones
the sim node publishes and a bag records), and MapGoals passes them to a MappingSession,
the live node's and `csom replay`'s code: the map the robot explores from is, at each
instant, the map a replay of the run's bag holds at that sim time (as far as the session's
reorder window has released the messages). The goal is the map's cheapest frontier
(csom_mapper.core.frontiers), the pose the session's fused estimate, never the true pose.

The controller runs inside the sim's step, before that step's messages exist, so the map it
reads is the one of the frames before: the same seed gives the same run, map and goals, to
the bit. The live node publishes the same goals (csom_mapper.ros.mapper_node, `explore`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from csom_mapper.core.frontiers import FrontierParams
from csom_mapper.core.grid_frontiers import GridFrontierParams, GridFrontierPlanner
from csom_mapper.pipeline.channels import absolute_topic, topic_routes
from csom_mapper.pipeline.goals import SessionGoals
from csom_mapper.pipeline.session import MappingSession
from msg_defs import contract
from msg_defs.parsers import Rejection, parse_range
from sim_bridge.controllers import FrontierExplorer
from sim_bridge.physics import PhysicsWorld
from sim_bridge.sim import SimConfig, Simulation

if TYPE_CHECKING:  # annotations only
    from msg_defs.sim_messages import TopicMessage
    from sim_bridge.world_spec import WorldSpec

__all__ = ['GridGoals', 'MapGoals', 'exploring_simulation']

#: topic (absolute) -> (session channel, IR key): what the fused session reads of the sim's
#: messages, the IMU included (csom_mapper.evaluation.scoring's routes)
_ROUTES = {absolute_topic(t): route for t, route in topic_routes('fused', imu=True).items()}


class MapGoals(SessionGoals):
    """The mapper's side of the loop: a session fed as the sim runs, its map's next goal
    (csom_mapper.pipeline.goals, the live node's code)."""

    def feed(self, messages: Iterable[TopicMessage]) -> None:
        """One frame's messages, to the session (topics it does not read are skipped)."""
        handle = self.session.handle
        for m in messages:
            route = _ROUTES.get(absolute_topic(m.topic))
            if route is not None:
                handle(route[0], m.msg, route[1])

    def plan(self, t: float) -> Sequence[tuple[float, float]] | None:
        """The way from the robot to its goal at sim time t; None (and `finished`) when the
        map has no frontier left, or the robot has no pose yet."""
        goal = self.next_goal(t)
        return None if goal is None else goal.path


class GridGoals(MapGoals):
    """The grid-frontier baseline's side of the loop (csom_mapper.core.grid_frontiers):
    the same session and pose estimate, and an occupancy grid of the same IR readings, each
    ray cast from the pose estimate when its message comes (the sensors' geometry of
    msg_defs.contract); the goals are explore_lite's on that grid."""

    def __init__(self, session: MappingSession, params: GridFrontierParams | None = None
                 ) -> None:
        super().__init__(session)
        self.grid_planner = GridFrontierPlanner(params)

    def feed(self, messages: Iterable[TopicMessage]) -> None:
        """One frame's messages, to the session, and each IR reading to the grid."""
        handle = self.session.handle
        for m in messages:
            route = _ROUTES.get(absolute_topic(m.topic))
            if route is None:
                continue
            handle(route[0], m.msg, route[1])
            if route[0] == 'range':
                self._ray(str(route[1]), m.msg)

    def _ray(self, key: str, msg: object) -> None:
        """An IR reading's ray into the grid from the pose estimate (none before one)."""
        pose = self.pose()
        reading = parse_range(msg)
        if pose is None or isinstance(reading, Rejection) or key not in contract.IR_KEYS:
            return
        x, y, yaw = pose
        angle = yaw + contract.IR_ANGLES[contract.IR_KEYS.index(key)]
        ox = x + contract.IR_OFFSET * math.cos(angle)
        oy = y + contract.IR_OFFSET * math.sin(angle)
        self.grid_planner.grid.add_ray(ox, oy, angle, reading.range, reading.max_range)

    def plan(self, t: float) -> Sequence[tuple[float, float]] | None:
        """The route to explore_lite's goal at sim time t; None (and `finished`) when the grid
        has no frontier left, or the robot has no pose yet."""
        pose = self.pose()
        if pose is None:
            return None
        self.requests += 1
        planned = self.grid_planner.next_goal(pose[:2], t)
        self.finished = self.grid_planner.finished
        if self.finished and self.finished_s is None:
            self.finished_s = t
        return None if planned is None else planned[1]

    def drop(self) -> None:
        """The robot found its goal closed: blacklisted, as explore_lite does a failed one."""
        goal = self.grid_planner.goal
        if goal is not None:
            self.grid_planner.blacklist.append(goal.centroid)
            self.grid_planner.goal = None
        self.closed += 1

    def facts(self) -> dict[str, Any]:
        """What the loop did, for run.json and csom eval's info."""
        g = self.grid_planner
        return {'goal_requests': self.requests, 'goals': g.goals, 'goals_paused': g.timeouts,
                'goals_closed': self.closed, 'finished_s': self.finished_s,
                'blacklisted': len(g.blacklist)}


def exploring_simulation(world: WorldSpec, config: SimConfig, seed: int,
                         session: MappingSession, *, params: FrontierParams | None = None,
                         time_limit: float = math.inf,
                         grid: bool = False) -> tuple[Simulation, MapGoals]:
    """A Simulation (config's rates and noise, seed's streams) driven to `session`'s map's
    goals (`grid`: the grid-frontier baseline's, GridGoals), and the MapGoals to feed each
    frame's messages to."""
    goals = GridGoals(session) if grid else MapGoals(session, params)
    # the grid knows nothing before the IR has swept round: the robot turns once first
    controller = FrontierExplorer(config.robot, goals, speed=config.speed,
                                  time_limit=min(time_limit, config.time_limit), look_first=grid)
    # the clearance probe parked after each query: a robot that turns back (as an explorer
    # does at every look) would otherwise meet it with its IR (sim_bridge.physics)
    physics = PhysicsWorld(world, robot_radius=config.robot.radius, park_after_query=True)
    return Simulation(world, config, seed, controller=controller, physics=physics), goals
