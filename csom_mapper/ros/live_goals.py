"""The frontier controller's goals over DDS: sim_node driving to a live mapper's goals.

`csom eval --controller frontier` closes the loop in one process (the map's planner asked
each second: csom_mapper/pipeline/exploring.py). With `controller: frontier`, sim_node
closes it over DDS instead, as a robot would with the mapper on board: `LiveGoals` is the
`FrontierExplorer`'s `GoalSource` (sim_bridge/controllers.py) fed by mapper_node's outputs
with `explore` on (csom_mapper/ros/goal_outputs.py):

- the pose: the mapper's estimate on csom/pose (PoseWithCovarianceStamped, 'map'): the
  robot drives by what the mapper believes, never by the sim's true pose;
- the way: the last route on csom/next_goal_path (nav_msgs/Path, from the robot to the
  goal), latched, so a sim that subscribes late gets the route of now;
- the end: csom/exploration_finish (Bool) true: no frontier left, the controller is done
  (the sim's exit_at_path_end then ends the run);
- a goal found closed: a request on csom/drop_goal (std_srvs/Trigger, not waited for), and
  the route is forgotten until the mapper publishes the next.

All names are relative, so a namespace applies to both nodes alike. Unlike the in-process
loop the run is not deterministic: when a route arrives depends on DDS and the two
processes' timing.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract
from msg_defs.parsers import quaternion_to_yaw

__all__ = ['LiveGoals']


class LiveGoals:
    """A GoalSource over the mapper's topics (module docstring)."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.finished = False
        self._pose: tuple[float, float, float] | None = None
        self._path: tuple[tuple[float, float], ...] | None = None
        self.poses = 0  # pose estimates received
        self.routes = 0  # routes received
        self.drops = 0  # goals found closed, told to the mapper
        node.create_subscription(PoseWithCovarianceStamped, contract.POSE_ESTIMATE.name,
                                 self._on_pose, to_rclpy_qos(contract.POSE_ESTIMATE.sub_qos))
        node.create_subscription(Path, contract.NEXT_GOAL_PATH.name, self._on_path,
                                 to_rclpy_qos(contract.NEXT_GOAL_PATH.sub_qos))
        node.create_subscription(Bool, contract.EXPLORATION_FINISH.name, self._on_finish,
                                 to_rclpy_qos(contract.EXPLORATION_FINISH.sub_qos))
        self._drop = node.create_client(Trigger, contract.DROP_GOAL.name)

    def _on_pose(self, msg: Any) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self._pose = (float(p.x), float(p.y), quaternion_to_yaw(q.x, q.y, q.z, q.w))
        self.poses += 1

    def _on_path(self, msg: Any) -> None:
        points = tuple((float(s.pose.position.x), float(s.pose.position.y))
                       for s in msg.poses)
        self._path = points if len(points) >= 2 else None
        self.routes += 1

    def _on_finish(self, msg: Any) -> None:
        if bool(msg.data) and not self.finished:
            self.node.get_logger().info('exploration finished: the mapper has no frontier left')
        self.finished = bool(msg.data)

    def pose(self) -> tuple[float, float, float] | None:
        """The mapper's last pose estimate (x, y, yaw in 'map'); None before the first."""
        return self._pose

    def plan(self, t: float) -> Sequence[tuple[float, float]] | None:
        """The last route the mapper published; None before one, or after a drop."""
        return self._path

    def drop(self) -> None:
        """The goal is closed: tell the mapper (csom/drop_goal) and wait for its next route."""
        self._path = None
        self.drops += 1
        if self._drop.service_is_ready():
            self._drop.call_async(Trigger.Request())
        else:
            self.node.get_logger().warning('goal closed, but no csom/drop_goal service: the '
                                           'mapper keeps the goal')
