"""The exploration outputs' messages (msg_defs.builders) and the goal's heading
(csom_mapper.pipeline.goals), in both message worlds' shapes, without DDS."""

from __future__ import annotations

import json
import math

import pytest

from csom_mapper.core.frontiers import Frontier
from csom_mapper.pipeline.goals import FINISHED, NO_POSE, goal_heading, goal_reply
from msg_defs.builders import build_path, build_pose_stamped
from msg_defs.types import RosbagsTypes, jazzy_typestore

T = RosbagsTypes(jazzy_typestore())


def _yaw(q: object) -> float:
    return 2 * math.atan2(q.z, q.w)  # type: ignore[attr-defined]


def test_a_path_faces_each_next_point_and_keeps_its_points() -> None:
    """Each pose faces the next point; a repeated point and the last keep the yaw before."""
    points = [(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (1.0, 2.0)]
    path = build_path(T, 5_000_000_000, 'map', points)
    assert path.header.frame_id == 'map' and path.header.stamp.sec == 5
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == points
    yaws = [_yaw(p.pose.orientation) for p in path.poses]
    assert yaws == pytest.approx([0.0, 0.0, math.pi / 2, math.pi / 2])
    assert all(p.header.frame_id == 'map' for p in path.poses)


def test_a_goal_pose_is_planar_and_refuses_nan() -> None:
    """x, y on the ground, yaw about z; a NaN is a clear ValueError."""
    pose = build_pose_stamped(T, 1, 'map', 1.5, -2.0, math.pi / 4)
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (1.5, -2.0, 0.0)
    assert _yaw(pose.pose.orientation) == pytest.approx(math.pi / 4)
    with pytest.raises(ValueError, match='pose'):
        build_pose_stamped(T, 1, 'map', math.nan, 0.0, 0.0)


def test_the_goal_faces_along_its_last_leg() -> None:
    """Out into the unknown: the direction of the route's last leg; 0 for a single point."""
    goal = Frontier((2.0, 1.0), 0, 0, 0.5, (0,), 2.0, 1.0, ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)))
    assert goal_heading(goal) == pytest.approx(math.pi / 2)
    alone = Frontier((2.0, 1.0), 0, 0, 0.5, (0,), 0.0, 0.0, ((2.0, 1.0),))
    assert goal_heading(alone) == 0.0


def test_the_goal_services_reply_is_the_goal_its_route_and_why_not() -> None:
    """csom/get_next_goal's JSON (goal_reply): a hand-made frontier's point, the yaw of its
    last leg, its route, gain and length; without a goal, success false and the reason:
    no pose yet, or finished."""
    goal = Frontier(point=(2.0, 1.0), waypoint=3, direction=5, gain=0.4, route=(0, 3),
                    route_length=2.5, cost=1.7, path=((0.0, 0.0), (1.0, 0.0), (2.0, 1.0)))
    ok, reply = goal_reply(goal, finished=False, stamp=12.5, frame='map')
    assert ok
    assert reply['goal'] == {'x': 2.0, 'y': 1.0, 'yaw': pytest.approx(math.pi / 4)}
    assert reply['path'] == [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]
    assert (reply['gain_m2'], reply['route_length_m']) == (0.4, 2.5)
    assert (reply['frame_id'], reply['stamp'], reply['finished']) == ('map', 12.5, False)
    assert json.loads(json.dumps(reply, allow_nan=False)) == reply
    ok, reply = goal_reply(None, finished=False, stamp=None, frame='map')
    assert not ok and reply['goal'] is None and reply['path'] == []
    assert reply['reason'] == NO_POSE and reply['finished'] is False
    ok, reply = goal_reply(None, finished=True, stamp=30.0, frame='map')
    assert not ok and reply['reason'] == FINISHED and reply['finished'] is True
