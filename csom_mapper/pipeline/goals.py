"""The next goal of a robot that explores, from a mapping session: the live node's and the
in-process sim loop's one code (no rclpy, no sim).

`SessionGoals` asks the session's map for its cheapest frontier (csom_mapper.core.frontiers)
from the session's fused pose estimate, at a time the caller gives (the estimate's own stamp
in mapper_node, the sim time in `csom eval --controller frontier`), so the goals follow the
data's clock and a recorded run gives the same goals again. `finished` once the map has no
frontier left; a frontier can come back (a new way seen), and `finished` with it goes.
"""

from __future__ import annotations

import math
from typing import Any, Final

from csom_mapper.core.frontiers import Frontier, FrontierParams, FrontierPlanner
from csom_mapper.pipeline.session import MappingSession

__all__ = ['FINISHED', 'NO_POSE', 'SessionGoals', 'goal_heading', 'goal_reply']

#: goal_reply's reason before the session has a pose estimate in the map
NO_POSE: Final = 'no pose estimate yet: the goals start from the fused pose'
#: goal_reply's reason once the map has no frontier left
FINISHED: Final = 'exploration finished: the map has no frontier left'


class SessionGoals:
    """A session's map's next goal for the robot at the session's pose estimate."""

    def __init__(self, session: MappingSession, params: FrontierParams | None = None) -> None:
        self.session = session
        self.planner = FrontierPlanner(params)
        self.finished = False
        self.finished_s: float | None = None  # the first time the map had no frontier left
        self.requests = 0
        self.closed = 0  # goals the robot found closed
        # a team's robot: the goals other robots keep (csom_mapper/core/team_goals.py), and
        # the distance (m) its goals keep from them
        self.avoid: tuple[tuple[float, float], ...] = ()
        self.avoid_radius = 1.0
        self.seen: tuple[tuple[float, float], ...] = ()  # where other robots drove
        self.seen_radius = 0.5

    def pose(self) -> tuple[float, float, float] | None:
        """The session's fused pose (x, y, yaw), None until it is a map position."""
        estimate = self.session.pose_estimate()
        return None if estimate is None else (estimate.x, estimate.y, estimate.yaw)

    def next_goal(self, t: float) -> Frontier | None:
        """The goal at time t (s) for the robot at the pose estimate; None when the map has
        no frontier left (`finished`) or the robot has no pose yet (not `finished`)."""
        pose = self.pose()
        if pose is None:
            return None
        self.requests += 1
        goal = self.planner.next_goal(self.session.som, pose[:2], t, avoid=self.avoid,
                                      avoid_radius=self.avoid_radius, seen=self.seen,
                                      seen_radius=self.seen_radius)
        self.finished = self.planner.finished
        if self.finished and self.finished_s is None:
            self.finished_s = t
        return goal

    def drop(self) -> None:
        """The robot found its goal closed: the planner drops it for good."""
        self.planner.drop()
        self.closed += 1

    def facts(self) -> dict[str, Any]:
        """What the loop did, for run.json and csom eval's info."""
        return {'goal_requests': self.requests, 'goals': self.planner.goals,
                'goals_paused': self.planner.timeouts, 'goals_closed': self.closed,
                'finished_s': self.finished_s,
                **({'goals_yielded': self.planner.yielded} if self.planner.yielded else {})}


def goal_heading(goal: Frontier) -> float:
    """The yaw (rad, from east) a robot arriving at the goal faces: along the route's last
    leg, out into the unknown (0 for a route of one point)."""
    path = goal.path
    if len(path) < 2:
        return 0.0
    (ax, ay), (bx, by) = path[-2], path[-1]
    return math.atan2(by - ay, bx - ax) if (ax, ay) != (bx, by) else 0.0


def goal_reply(goal: Frontier | None, *, finished: bool, stamp: float | None,
               frame: str) -> tuple[bool, dict[str, Any]]:
    """csom/get_next_goal's answer (std_srvs/Trigger: success and the message's JSON object,
    docs/exploration.md): the goal (x, y and the yaw of `goal_heading`), its route as [x, y]
    points from the robot, its gain (m^2) and route length (m), `finished`, the frame and
    the pose estimate's stamp (s); without a goal success is false, goal null, path empty,
    and `reason` says why (NO_POSE, FINISHED)."""
    reply: dict[str, Any] = {'frame_id': frame, 'stamp': stamp, 'finished': bool(finished)}
    if goal is None:
        reply.update(goal=None, path=[], reason=FINISHED if finished else NO_POSE)
        return False, reply
    reply.update(goal={'x': goal.point[0], 'y': goal.point[1], 'yaw': goal_heading(goal)},
                 path=[[x, y] for x, y in goal.path], gain_m2=goal.gain,
                 route_length_m=goal.route_length)
    return True, reply
