"""The wall heading: straight walls seen by the IR measure the heading against the building's
axes; corners, rubble, short walls and walls off the axes measure nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from csom_mapper import cli
from csom_mapper.core.wall_heading import WallHeading, WallHeadingParams, WallSighting
from csom_mapper.pipeline.pose_filter import PoseFilter, PoseFilterParams
from csom_mapper.pipeline.simulate import BAG_DIR, RUN_FILE

LEFT = math.pi / 2


def drive_along(finder: WallHeading, wall_y: float, *, steps: int = 40, speed: float = 0.03,
                map_yaw: float = 0.0, yaw_variance: float = 1e-4, local_yaw: float = 0.0,
                start: float = 0.0, noise: float = 0.0, seed: int = 0) -> list[WallSighting]:
    """The robot drives along the local x axis at 0.3 m/s (10 Hz), its left beam hitting a
    wall at y = `wall_y` of its dead-reckoning frame (whose yaw is `local_yaw`); the walls
    found, with the filter's map yaw `map_yaw`."""
    rng = np.random.default_rng(seed)
    out: list[WallSighting] = []
    c, s = math.cos(local_yaw), math.sin(local_yaw)
    for k in range(steps):
        t = start + 0.1 * k
        ax = speed * k  # along the wall, in the wall's frame
        x, y = c * ax, s * ax
        d = wall_y + float(rng.uniform(-noise, noise))
        out += finder.observe(t, (x, y, local_yaw), [('left', LEFT, d), ('front', 0.0, None)],
                              map_yaw, yaw_variance)
    return out


def test_a_straight_wall_measures_the_heading_error() -> None:
    """The map's yaw 0.05 rad off a wall along the axis: the wall says the heading is 0."""
    finder = WallHeading(axis_deg=0.0)
    walls = drive_along(finder, 0.4, map_yaw=0.05)
    assert len(walls) >= 2
    for w in walls:
        assert w.yaw == pytest.approx(0.0, abs=1e-9)
        assert w.local_direction == pytest.approx(0.0, abs=1e-9) or \
            w.local_direction == pytest.approx(math.pi, abs=1e-9)
        # the wall's straying from the axes, and the line's own: 12 sigma^2 / (n span^2)
        # with sigma the IR's 3 mm, n >= 6 hits and a span of 0.2 m or more
        assert math.radians(1.0) ** 2 < w.variance < math.radians(1.0) ** 2 + 4.5e-4


def test_the_axes_repeat_every_90_degrees() -> None:
    """A wall along north (local yaw 90 deg) measures against the same axes."""
    finder = WallHeading(axis_deg=0.0)
    walls = drive_along(finder, 0.4, local_yaw=math.pi / 2, map_yaw=math.pi / 2 - 0.03)
    assert walls and all(w.yaw == pytest.approx(math.pi / 2, abs=1e-9) for w in walls)


def test_the_axes_are_learnt_while_the_heading_is_good() -> None:
    """'auto': nothing is measured until `learn_lines` walls gave the axes (a building at
    30 degrees); a heading sigma above `learn_yaw_sigma` teaches nothing."""
    finder = WallHeading(WallHeadingParams(learn_lines=3))
    tilt = math.radians(30.0)
    assert drive_along(finder, 0.4, local_yaw=tilt, map_yaw=tilt,
                       yaw_variance=math.radians(5.0) ** 2) == []
    assert finder.axis is None
    assert finder.walls >= 1
    learnt = drive_along(finder, 0.4, local_yaw=tilt, map_yaw=tilt, steps=120, start=10.0)
    assert finder.axis == pytest.approx(tilt, abs=1e-9)
    assert learnt  # the walls after the third measure
    later = drive_along(finder, 0.4, local_yaw=tilt, map_yaw=tilt + 0.02, start=30.0)
    assert later and all(w.yaw == pytest.approx(tilt, abs=1e-9) for w in later)


def test_short_walls_rubble_and_no_hits_measure_nothing() -> None:
    """A wall shorter than `min_span`, hits scattered 3 cm off a line, a beam that reads
    nothing: no wall."""
    assert drive_along(WallHeading(axis_deg=0.0), 0.4, steps=7) == []  # 0.18 m
    assert drive_along(WallHeading(axis_deg=0.0), 0.4, noise=0.05, steps=60) == []
    finder = WallHeading(axis_deg=0.0)
    for k in range(60):
        assert finder.observe(0.1 * k, (0.03 * k, 0.0, 0.0), [('left', LEFT, None)], 0.0,
                              1e-4) == []
    assert finder.walls == 0


def test_a_corner_is_not_a_wall_but_the_wall_after_it_is() -> None:
    """Hits along a wall, then round a corner: the mixed window is no line; once the second
    wall fills the window it is one, along the other axis."""
    finder = WallHeading(WallHeadingParams(min_points=6, window_s=4.0), axis_deg=0.0)
    out = []
    for k in range(80):
        t = 0.1 * k
        # the first wall, 0.15 m of it (too short alone), then round the corner the next
        # runs north, 4 cm beyond the first's end
        point = (0.03 * k, 0.4) if k < 6 else (0.19, 0.4 + 0.03 * (k - 5))
        # the robot stands still and its beam sweeps (its local pose at the origin, yaw 0)
        d = math.hypot(*point)
        angle = math.atan2(point[1], point[0])
        out += finder.observe(t, (0.0, 0.0, 0.0), [('left', angle, d)], 0.01, 1e-4)
    assert out
    assert all(abs(math.remainder(w.local_direction - math.pi / 2, math.pi)) < 1e-6
               for w in out)
    assert all(w.yaw == pytest.approx(0.0, abs=1e-9) for w in out)


def test_the_filter_takes_a_wall_heading_and_gates_one_off_the_axes() -> None:
    """A wall 0.02 rad off pulls the yaw; one 0.5 rad off (a wall that is not on the axes)
    is refused and counted, and no number of them re-initialises the yaw."""
    f = PoseFilter(PoseFilterParams())
    f.start_at(0.0, 0.0, 0.0, 0.01)
    f.predict_odometry(0.0, 0.0, 0.0, 0.0)  # odometry: the yaw is no GPS-only random walk
    f.update_yaw(0.0, 0.0, 1e-4)
    r = f.update_wall_heading(0.1, 0.02, 1e-4)
    assert r.accepted and 0.005 < f.state().yaw < 0.02
    yaw = f.state().yaw
    for k in range(20):
        f.predict_odometry(0.2 + 0.1 * k, 0.0, 0.0, 0.0)
        assert not f.update_wall_heading(0.2 + 0.1 * k, 0.5, 1e-4).accepted
    assert f.state().yaw == yaw
    counts = f.counters()
    assert (counts.wall_accepted, counts.wall_rejected) == (1, 20)
    assert (counts.heading_accepted, counts.yaw_resets) == (0, 0)


def test_a_learnt_axis_says_so_and_follows_the_filter() -> None:
    """'auto_state': a learnt axis is `learnt`, its variance the walls' scatter over their
    number (at least wall_sigma's), and it follows the filter's estimate; 'auto' keeps its
    axis; given axes are exact and stay."""
    kept = WallHeading(WallHeadingParams(learn_lines=3))  # 'auto': learnt and kept
    drive_along(kept, 0.4, steps=120)
    assert kept.axis is not None and not kept.learnt
    kept.follow(0.3)
    assert kept.axis == pytest.approx(0.0, abs=1e-9)
    finder = WallHeading(WallHeadingParams(learn_lines=3), as_state=True)  # 'auto_state'
    assert not finder.learnt
    drive_along(finder, 0.4, steps=120)
    assert finder.learnt and finder.axis == pytest.approx(0.0, abs=1e-9)
    assert finder.axis_variance == pytest.approx(math.radians(1.0) ** 2 / 3, rel=1e-9)
    finder.follow(-0.01)  # the filter's axis, just below 0: the axes repeat every right angle
    assert finder.axis == pytest.approx(LEFT - 0.01, abs=1e-12)
    walls = drive_along(finder, 0.4, map_yaw=0.02, start=20.0)
    assert walls and all(w.axis == finder.axis for w in walls)
    given = WallHeading(axis_deg=10.0, as_state=True)
    given.follow(0.3)
    assert not given.learnt and given.axis == pytest.approx(math.radians(10.0))
    assert given.axis_variance == 0.0


def _filter_off_by(error: float, sigma: float) -> PoseFilter:
    """A filter at rest whose heading is `error` rad off the truth (0), with that sigma."""
    f = PoseFilter(PoseFilterParams())
    f.start_at(0.0, 0.0, 0.0, 0.01)
    f.predict_odometry(0.0, 0.0, 0.0, 0.0)
    f.update_yaw(0.0, error, sigma * sigma)
    return f


def test_a_learnt_axis_is_a_state_that_what_corrects_the_heading_corrects() -> None:
    """Walls learnt while the heading was 1 degree off give an axis 1 degree off. As a state
    (its error the heading's) the walls hold the heading only against it, and headings that
    know better (here absolute ones, as the GPS course along a long leg is) bring both back;
    a fixed axis would hold the heading near its own error."""
    off, sigma = math.radians(1.0), math.radians(1.5)
    true_headings = [(0.1 * k, 0.0) for k in range(1, 200)]

    def run(as_state: bool) -> PoseFilter:
        f = _filter_off_by(off, sigma)
        axis = off  # a wall along the true axis, turned into map by the heading off by `off`
        if as_state:
            f.learn_wall_axis(axis, math.radians(1.0) ** 2 / 8)
            held = f.wall_axis()
            assert held is not None and held[0] == pytest.approx(off)
            # the axis's error is the heading's: yaw - axis is known to the scatter alone
            pm = f._covariance
            assert pm[2][2] - 2 * pm[2][7] + pm[7][7] == pytest.approx(
                math.radians(1.0) ** 2 / 8)
        for stamp, truth in true_headings:
            f.predict_odometry(stamp, 0.0, 0.0, 0.0)
            # the wall's direction against the robot is the truth's: yaw_m = axis - 0
            assert f.update_wall_heading(stamp, axis, math.radians(1.0) ** 2, axis).accepted
            f.update_yaw(stamp, truth, math.radians(3.0) ** 2)
        return f

    held = run(True)
    axis = held.wall_axis()
    assert axis is not None
    assert abs(math.remainder(axis[0], LEFT)) < math.radians(0.1)
    assert abs(held.state().yaw) < math.radians(0.1)
    fixed = run(False)
    assert fixed.wall_axis() is None
    assert fixed.state().yaw > math.radians(0.3)  # the fixed axis holds it off


def test_the_axis_state_is_taken_once_and_checked() -> None:
    """A second `learn_wall_axis` is ignored; a bad variance or a NaN axis is refused."""
    from csom_mapper.pipeline.pose_filter import PoseFilterError
    f = _filter_off_by(0.0, 0.01)
    with pytest.raises(PoseFilterError, match='variance'):
        f.learn_wall_axis(0.0, -1.0)
    with pytest.raises(PoseFilterError):
        f.learn_wall_axis(math.nan, 0.0)
    assert f.wall_axis() is None
    f.learn_wall_axis(0.1, 1e-5)
    f.learn_wall_axis(0.5, 1e-5)
    held = f.wall_axis()
    assert held is not None and held[0] == pytest.approx(0.1)
    # the position's reset from a fix keeps the axis's block with the heading's
    f.update_gps(1.0, 50.0, 50.0, [[0.01, 0.0], [0.0, 0.01]])
    for k in range(6):
        f.predict_odometry(1.0 + k, 0.0, 0.0, 0.0)
        f.update_gps(1.0 + k, 50.0, 50.0, [[0.01, 0.0], [0.0, 0.01]])
    assert f.counters().gps_resets >= 1
    again = f.wall_axis()
    assert again is not None and again[1] == pytest.approx(held[1])
    assert len(f._covariance) == 8 and all(len(row) == 8 for row in f._covariance)


def test_the_local_pose_is_the_motion_alone() -> None:
    """The dead-reckoning frame follows the odometry and the gyro, never a fix's correction."""
    f = PoseFilter(PoseFilterParams())
    f.start_at(0.0, 0.0, 0.0, 0.01)
    f.update_yaw(0.0, 0.0, 1e-4)
    for k in range(1, 11):
        f.predict_odometry(0.1 * k, 0.1 * k, 0.0, 0.0)
    f.update_gps(1.0, 1.5, 0.3, [[0.09, 0.0], [0.0, 0.09]])
    assert f.state().x > 0.95  # the fix pulled the estimate
    local = f.local_pose()  # from the first odometry pose (the reference) on: 0.9 m
    assert local is not None
    assert (local.x, local.y, local.yaw) == pytest.approx((0.9, 0.0, 0.0), abs=1e-12)
    f.update_gps(2.5, 1.0, 0.0, [[0.09, 0.0], [0.0, 0.09]])  # 1.5 s without odometry
    assert f.local_pose() is None


def test_bad_params_are_refused() -> None:
    """Each tunable's range is checked."""
    with pytest.raises(ValueError, match='min_points'):
        WallHeadingParams(min_points=1)
    with pytest.raises(ValueError, match='wall_sigma'):
        WallHeadingParams(wall_sigma=0.0)


def test_a_wall_off_the_axes_does_not_tilt_the_learnt_axes() -> None:
    """'auto' with a leaning slab among the first walls: the axes come from the walls that
    agree (modulo 90 degrees), not from their mean with the slab."""
    finder = WallHeading(WallHeadingParams(learn_lines=4))
    t = 0.0
    for yaw in (0.0, math.radians(30.0), math.pi / 2, 0.0):
        drive_along(finder, 0.4, steps=12, local_yaw=yaw, map_yaw=yaw, start=t)
        t += 10.0
    assert finder.walls == 4
    assert finder.axis == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow
def test_a_drifting_gyro_is_held_to_the_walls_in_a_replay(tmp_path: Path) -> None:
    """The paper world with the realistic gyro and wheels: `csom replay --wall-heading auto`
    learns the world's axes (0 deg) from its walls, fuses their headings, and the fused
    heading ends closer to the truth than without them; off, the report has no walls."""
    run = tmp_path / 'run'
    assert cli.main(['simulate', '--duration', '40', '--quiet', '--camera-rate', '0',
                     '--imu-faults', 'realistic', '--odom-faults', 'realistic', '--seed', '2',
                     '--out', str(run)]) == 0
    truth_yaw = json.loads((run / RUN_FILE).read_text())['trajectory'][-1][3]
    reports = {}
    # the walls against none under one GPS model, the bias's share fixed at its prior (the
    # estimated share, the default, holds the heading better without walls too: the last mode)
    for mode in ('off', 'auto', 'auto_state', 'auto_estimated_share'):
        out = tmp_path / mode
        extra = ['--wall-position'] if mode == 'auto_state' else []
        share = [] if mode == 'auto_estimated_share' else ['--gps-share-window', '0']
        assert cli.main(['replay', str(run / BAG_DIR), '--pose-source', 'fused',
                         '--wall-heading', mode.removesuffix('_estimated_share'),
                         '--no-figure', *extra, *share, '--out', str(out)]) == 0
        reports[mode] = json.loads((out / 'replay.json').read_text())
    assert reports['off']['walls'] == {}
    walls = reports['auto']['walls']
    assert walls['walls'] >= 15 and walls['accepted'] >= 10
    assert walls['axis_deg'] == pytest.approx(0.0, abs=1.0) or \
        walls['axis_deg'] == pytest.approx(90.0, abs=1.0)
    assert walls['axis_sigma_deg'] is None and 'seen_again' not in walls
    # the axis as the filter's state: its sigma said, and the walls seen again counted
    held = reports['auto_state']['walls']
    assert held['accepted'] >= 10 and 0.0 < held['axis_sigma_deg'] < 2.0
    assert held['offsets_accepted'] + held['offsets_rejected'] <= held['seen_again']
    assert abs(math.remainder(math.radians(held['axis_deg']), math.pi / 2)) < math.radians(1.0)
    errors = {mode: abs(math.remainder(r['final_pose']['yaw'] - truth_yaw, 2 * math.pi))
              for mode, r in reports.items()}
    assert errors['auto'] < 0.5 * errors['off']  # measured: 0.0096 rad against 0.026
    # the axis held only as well as the fixes' course holds it: measured 0.019 rad here
    assert errors['auto_state'] < errors['off']
    # measured: 0.0082 rad, and 0.016 rad with the share estimated and no walls
    assert errors['auto_estimated_share'] < errors['auto']
