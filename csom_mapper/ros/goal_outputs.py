"""The exploring robot's goals on DDS: mapper_node's `explore` outputs.

Every `explore_period` s (steady clock) the node asks its session's map for the next goal
(csom_mapper.pipeline.goals, the code `csom eval --controller frontier` drives the sim
with) at the fused pose estimate, timed by the estimate's stamp, and publishes, all latched
(reliable, transient local, depth 1: a late joiner gets the goal of now):

- csom/next_goal (geometry_msgs/PoseStamped, 'map'): the cheapest frontier, facing along the
  route's last leg: a NavigateToPose goal as it stands;
- csom/next_goal_path (nav_msgs/Path): the route to it over the map's trusted graph, from
  the robot (a Nav2 user may follow it with FollowPath, or leave it to the planner);
- csom/exploration_finish (std_msgs/Bool): true once the map has no frontier left, false
  while it has, on change;

and serves csom/get_next_goal (std_srvs/Trigger): on each request it asks for the goal now,
as the timer does (publishing what changed), and answers with it as JSON
(csom_mapper.pipeline.goals.goal_reply): success false, with the reason, before the first
pose estimate and once the map has no frontier left. csom/drop_goal (std_srvs/Trigger) is
the robot's word that it found its goal closed (an obstacle just before it: the sim's
frontier controller calls it, as `csom eval`'s loop drops the goal in process): the planner
drops it for good and the next goal goes out at once.

A goal is published when the planner chooses it, and again only when its frontier has
moved farther than the planner's merge radius as the map learns (a Nav2 bridge sends one
NavigateToPose per message, and a relay to Nav2's goal_pose preempts nothing on its own);
its route whenever it changed (the map's nodes move a little as it learns). The messages
are built by msg_defs.builders (the message layer).
"""

from __future__ import annotations

import json
import math
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from csom_mapper.core.frontiers import Frontier
from csom_mapper.pipeline.goals import SessionGoals, goal_heading, goal_reply
from csom_mapper.pipeline.session import MappingSession
from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract
from msg_defs.builders import build_path, build_pose_stamped
from msg_defs.types import RclpyTypes

__all__ = ['GoalOutputs']

_TYPES = RclpyTypes()


def _qos(spec: contract.TopicSpec) -> QoSProfile:
    return to_rclpy_qos(spec.pub_qos)


class GoalOutputs:
    """csom/next_goal, csom/next_goal_path, csom/exploration_finish and the service
    csom/get_next_goal of one session."""

    def __init__(self, node: Node, session: MappingSession) -> None:
        self.node = node
        self.session = session
        self.goals = SessionGoals(session)
        NextGoal = _TYPES.get(contract.NEXT_GOAL.msg_type)
        Path = _TYPES.get(contract.NEXT_GOAL_PATH.msg_type)
        self.goal_pub = node.create_publisher(NextGoal, contract.NEXT_GOAL.name,
                                              _qos(contract.NEXT_GOAL))
        self.path_pub = node.create_publisher(Path, contract.NEXT_GOAL_PATH.name,
                                              _qos(contract.NEXT_GOAL_PATH))
        self.finish_pub = node.create_publisher(Bool, contract.EXPLORATION_FINISH.name,
                                                _qos(contract.EXPLORATION_FINISH))
        node.create_service(Trigger, contract.GET_NEXT_GOAL.name, self._on_get_next_goal)
        node.create_service(Trigger, contract.DROP_GOAL.name, self._on_drop_goal)
        self.published = 0  # goals published
        self.served = 0  # csom/get_next_goal requests answered
        self._last_path: tuple[tuple[float, float], ...] | None = None
        self._last_goal = -1  # the planner's goal count at the last goal published
        self._last_point: tuple[float, float] | None = None  # where that goal was published
        self._finished: bool | None = None

    def reset(self) -> None:
        """A new map (csom/reset, a restarted sim): the planner starts over too."""
        self.goals = SessionGoals(self.session)
        self._last_path = None
        self._last_goal = -1
        self._last_point = None
        self._finished = None

    def update(self) -> Frontier | None:
        """Ask for the goal now and publish what changed; the goal, or None."""
        estimate = self.session.pose_estimate()
        if estimate is None or estimate.stamp is None:
            return None
        goal = self.goals.next_goal(float(estimate.stamp))
        finished = self.goals.finished
        if finished != self._finished:
            self.finish_pub.publish(Bool(data=finished))
            self._finished = finished
            if finished:
                self.node.get_logger().info('exploration finished: the map has no frontier left')
        if goal is None:
            self._last_path = None
            return None
        stamp = round(float(estimate.stamp) * 1e9)
        frame = contract.NEXT_GOAL.frame_id
        chosen = self.goals.planner.goals
        # a kept goal follows its frontier as the map learns: once it has moved farther than
        # the planner's merge radius from the point published, it goes out again, so that a
        # consumer of the topic (a Nav2 bridge) never drives to a stale point
        moved = self._last_point is not None and math.dist(
            goal.point[:2], self._last_point) > self.goals.planner.params.merge_radius
        if chosen != self._last_goal or moved:
            self.goal_pub.publish(build_pose_stamped(_TYPES, stamp, frame, goal.point[0],
                                                     goal.point[1], goal_heading(goal)))
            self._last_goal = chosen
            self._last_point = (goal.point[0], goal.point[1])
            self.published += 1
        if goal.path != self._last_path:
            self.path_pub.publish(build_path(_TYPES, stamp, frame, goal.path))
            self._last_path = goal.path
        return goal

    def _on_get_next_goal(self, _req: Trigger.Request,
                          res: Trigger.Response) -> Trigger.Response:
        """csom/get_next_goal: the goal asked for now (`update`), as goal_reply's JSON."""
        goal = self.update()
        estimate = self.session.pose_estimate()
        stamp = None if estimate is None or estimate.stamp is None else float(estimate.stamp)
        res.success, reply = goal_reply(goal, finished=self.goals.finished, stamp=stamp,
                                        frame=contract.NEXT_GOAL.frame_id)
        res.message = json.dumps(reply, allow_nan=False)
        self.served += 1
        return res

    def _on_drop_goal(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """csom/drop_goal: the goal held is dropped for good (SessionGoals.drop) and the next
        one published (`update`); success false when no goal is held."""
        if self.goals.planner.goal is None:
            res.success, res.message = False, 'no goal is held: nothing to drop'
            return res
        self.goals.drop()
        self._last_goal = -1  # the next goal goes out even where it is the dropped one's
        goal = self.update()
        res.success = True
        res.message = 'goal dropped; ' + ('no goal left' if goal is None else
                                         f'next goal ({goal.point[0]:.2f}, {goal.point[1]:.2f})')
        self.node.get_logger().info(f'csom/drop_goal: {res.message}')
        return res

    def diagnostics(self) -> list[tuple[str, Any]]:
        """The loop's counts for /diagnostics (explore.*)."""
        facts = self.goals.facts()
        return [(f'explore.{k}', v) for k, v in facts.items()] + [
            ('explore.published', self.published), ('explore.served', self.served),
            ('explore.finished', self.goals.finished)]
