"""The frontier explorer's look round (sim_bridge/controllers.py): at a new place it turns
once on the spot, a full turn at LOOK_RATE, and does not turn again within LOOK_SPACING."""

from __future__ import annotations

import math
from collections.abc import Sequence

from sim_bridge.controllers import LOOK_RATE, LOOK_SPACING, FrontierExplorer
from sim_bridge.robot import Pose2D, RobotConfig


class StraightAhead:
    """A goal source of a robot whose pose the test sets: a goal 2 m east of it."""

    finished = False

    def __init__(self) -> None:
        self.at = (0.0, 0.0, 0.0)

    def pose(self) -> tuple[float, float, float] | None:
        return self.at

    def plan(self, t: float) -> Sequence[tuple[float, float]] | None:
        x, y, _ = self.at
        return [(x, y), (x + 2.0, y)]

    def drop(self) -> None:
        """Never asked here."""


def _turning(left: float, right: float) -> bool:
    return left == -right and right > 0


def test_a_new_place_gets_one_full_turn_then_the_way_on() -> None:
    """At the start: a turn on the spot for 2 pi / (LOOK_RATE x the fastest turn), then
    forward; moved less than LOOK_SPACING no new turn, moved farther one more; look=False
    never turns (the control)."""
    robot = RobotConfig()
    source = StraightAhead()
    explorer = FrontierExplorer(robot, source)
    pose = Pose2D(0.0, 0.0, 0.0)
    turn_s = 2 * math.pi / (LOOK_RATE * 2 * robot.max_wheel_speed / robot.wheel_base)
    steps = [explorer.command(pose, None, k * 0.01) for k in range(300)]
    turning = [_turning(c.left, c.right) for c in steps]
    assert all(turning[:int(turn_s * 100) - 1]) and not any(turning[int(turn_s * 100) + 1:])
    assert steps[-1].left > 0 and steps[-1].right > 0  # on its way east
    source.at = (LOOK_SPACING - 0.05, 0.0, 0.0)
    near = explorer.command(pose, None, 3.5)
    assert not _turning(near.left, near.right) and explorer.looks == [(0.0, 0.0)]
    source.at = (LOOK_SPACING + 0.05, 0.0, 0.0)
    far = explorer.command(pose, None, 3.6)
    assert _turning(far.left, far.right) and len(explorer.looks) == 2
    blind = FrontierExplorer(robot, StraightAhead(), look=False)
    first = blind.command(pose, None, 0.0)
    assert first.left > 0 and first.right > 0 and blind.looks == []
