"""The pose EKF: fusion beats raw GPS, gating, dropouts, lock-out recovery, GPS-only, bad input."""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np
import pytest

from csom_mapper import CsomError
from csom_mapper.pipeline.pose_filter import (
    PoseFilter,
    PoseFilterError,
    PoseFilterParams,
    UpdateResult,
    chi2_quantile,
)

ODOM_DT = 0.05  # 20 Hz wheel odometry
GPS_EVERY = 4  # a fix every 4th odometry step: 5 Hz
HEADING = math.radians(30.0)  # the robot starts facing 30 deg in ENU; odom starts at yaw 0
SPEED = 0.3
GOOD2 = [[0.09, 0.0], [0.0, 0.09]]  # a fix covariance, 0.3 m sigma


class Truth(NamedTuple):
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray


def truth(shape: str, duration: float = 60.0) -> Truth:
    """True poses at the odometry rate: a straight line, or an L (a 90 deg left turn half way)."""
    n = round(duration / ODOM_DT)
    v = np.full(n, SPEED)
    w = np.zeros(n)
    if shape == 'L':
        turn = round(3.0 / ODOM_DT)  # in place, 3 s
        v[n // 2:n // 2 + turn] = 0.0
        w[n // 2:n // 2 + turn] = (math.pi / 2.0) / 3.0
    x, y, yaw = [0.0], [0.0], [HEADING]
    for i in range(n):
        mid = yaw[-1] + 0.5 * w[i] * ODOM_DT
        x.append(x[-1] + v[i] * ODOM_DT * math.cos(mid))
        y.append(y[-1] + v[i] * ODOM_DT * math.sin(mid))
        yaw.append(yaw[-1] + w[i] * ODOM_DT)
    return Truth(np.arange(n + 1) * ODOM_DT, np.array(x), np.array(y), np.array(yaw))


def odometry(tr: Truth, rng: np.random.Generator, slip: float = 0.02) -> np.ndarray:
    """Wheel odometry (x, y, yaw) in `odom` (starts at 0, 0, 0): the true increments 2 % long,
    with 2 mrad of yaw noise a step."""
    out = [(0.0, 0.0, 0.0)]
    for k in range(1, len(tr.t)):
        c, s = math.cos(tr.yaw[k - 1]), math.sin(tr.yaw[k - 1])
        ex, ey = tr.x[k] - tr.x[k - 1], tr.y[k] - tr.y[k - 1]
        bx, by = (1.0 + slip) * (c * ex + s * ey), (1.0 + slip) * (c * ey - s * ex)
        dyaw = (1.0 + slip) * (tr.yaw[k] - tr.yaw[k - 1]) + rng.normal(0.0, 0.002)
        ox, oy, oyaw = out[-1]
        c, s = math.cos(oyaw), math.sin(oyaw)
        out.append((ox + c * bx - s * by, oy + s * bx + c * by, oyaw + dyaw))
    return np.array(out)


def gps_noise(rng: np.random.Generator, noise: str) -> tuple[float, float, float]:
    """(east error, north error, variance): 'uniform' has sigma 0.3 m, 'gauss' sigma 1.0 m."""
    if noise == 'uniform':
        half = 0.3 * math.sqrt(3.0)
        ex, ey = rng.uniform(-half, half, 2)
        return float(ex), float(ey), 0.09
    ex, ey = rng.normal(0.0, 1.0, 2)
    return float(ex), float(ey), 1.0


class Run(NamedTuple):
    fused_sq: list[float]  # squared position error after each fix past the warm-up
    raw_sq: list[float]  # squared error of those fixes
    results: dict[int, UpdateResult]  # by odometry step
    states: list[tuple]  # state() after every input
    filt: PoseFilter


def run(shape: str, noise: str, seed: int, *, dropout: tuple[float, float] | None = None,
        outliers: dict[int, tuple[float, float]] | None = None, warm_up: float = 10.0,
        params: PoseFilterParams | None = None) -> Run:
    """Odometry at 20 Hz and fixes at 5 Hz through one filter; outliers add (de, dn) to the fix
    at an odometry step."""
    rng = np.random.default_rng(seed)
    tr = truth(shape)
    odom = odometry(tr, rng)
    f = PoseFilter(params)
    out = Run([], [], {}, [], f)
    for k, stamp in enumerate(tr.t.tolist()):
        f.predict_odometry(stamp, *odom[k].tolist())
        out.states.append(tuple(f.state()))
        if k % GPS_EVERY or (dropout and dropout[0] < stamp < dropout[1]):
            continue
        ex, ey, var = gps_noise(rng, noise)
        jump = (outliers or {}).get(k, (0.0, 0.0))
        res = f.update_gps(stamp, tr.x[k] + ex + jump[0], tr.y[k] + ey + jump[1],
                           [[var, 0.0], [0.0, var]])
        out.results[k] = res
        out.states.append(tuple(f.state()))
        if stamp >= warm_up:
            st = f.state()
            out.fused_sq.append((st.x - tr.x[k]) ** 2 + (st.y - tr.y[k]) ** 2)
            out.raw_sq.append(ex * ex + ey * ey)
    return out


def rms(values: list[float]) -> float:
    return math.sqrt(sum(values) / len(values))


@pytest.mark.parametrize('shape', ['straight', 'L'])
@pytest.mark.parametrize('noise', ['uniform', 'gauss'])
@pytest.mark.parametrize('seed', [1, 2])
def test_fusion_beats_raw_gps(shape: str, noise: str, seed: int) -> None:
    """With 2 % slip and a rotated odom frame the fused RMS error is well under the fixes'."""
    r = run(shape, noise, seed)
    assert rms(r.fused_sq) < 0.5 * rms(r.raw_sq)
    tr = truth(shape)
    yaw_error = math.remainder(r.filt.state().yaw - tr.yaw[-1], 2.0 * math.pi)
    assert abs(yaw_error) < math.radians(8.0)  # the 30 deg odom -> map rotation was learned
    assert r.filt.counters().gps_rejected <= 2


def test_a_5_m_outlier_is_gated_out() -> None:
    """A fix 5 m off (0.3 m noise) is rejected; the estimate does not move; the next is taken."""
    clean = run('straight', 'uniform', 3)
    bad = run('straight', 'uniform', 3, outliers={600: (3.0, -4.0)})  # at 30 s
    res = bad.results[600]
    assert not res.accepted and not res.reset
    assert res.mahalanobis_sq > chi2_quantile(0.999, 2)
    assert bad.results[604].accepted
    assert bad.filt.counters().gps_rejected == clean.filt.counters().gps_rejected + 1
    moved = max(math.hypot(a[1] - b[1], a[2] - b[2]) for a, b in zip(clean.states, bad.states,
                                                                     strict=True))
    assert moved < 0.03


def test_dropout_dead_reckons_and_recovers() -> None:
    """Through 10 s without fixes the estimate follows odometry, its sigma grows, fixes return."""
    tr = truth('L')
    # the white model: a GPS bias state would start the position's sigma at the bias's own
    r = run('L', 'uniform', 4, dropout=(25.0, 35.0), params=PoseFilterParams(gps_bias_share=0.0))
    sigma = [math.sqrt(max(np.linalg.eigvalsh(np.array(s[4])[:2, :2]))) for s in r.states]
    stamps = [s[0] for s in r.states]
    inside = [sg for st, sg in zip(stamps, sigma, strict=True) if 25.0 < st < 35.0]
    assert all(b >= a for a, b in itertools.pairwise(inside))
    assert inside[-1] > 2.0 * inside[0]
    for st, s in zip(stamps, r.states, strict=True):  # dead reckoning stays close to the truth
        if 25.0 < st < 35.0:
            k = round(st / ODOM_DT)
            assert math.hypot(s[1] - tr.x[k], s[2] - tr.y[k]) < 0.4
    after = [res for k, res in r.results.items() if k * ODOM_DT >= 35.0]
    assert all(res.accepted and not res.reset for res in after[:5])
    assert rms(r.fused_sq) < 0.5 * rms(r.raw_sq)


def test_odometry_gap_carried_by_fixes_is_not_counted_twice() -> None:
    """Odometry stops for 5 s while fixes go on (GPS-only meanwhile); when it resumes, its
    first increment (the whole gap) is not applied on top of what the fixes did."""
    rng = np.random.default_rng(7)
    f = PoseFilter()
    f.update_yaw(0.0, 0.0, 1e-4)
    for k in range(400):  # 20 s at 20 Hz, heading east at 0.3 m/s
        stamp = k * ODOM_DT
        if not 10.0 <= stamp < 15.0:
            f.predict_odometry(stamp, SPEED * stamp, 0.0, 0.0)
        if k % GPS_EVERY == 0:
            ex, ey = rng.normal(0.0, 0.3, 2)
            assert f.update_gps(stamp, SPEED * stamp + ex, ey, GOOD2).accepted
        assert abs(f.state().x - SPEED * stamp) < 0.8, stamp  # the gap's 1.5 m is not added
    assert f.counters().gps_rejected == 0


def test_agreeing_rejections_reinitialise_the_position() -> None:
    """A true divergence (odometry teleported 8 m) is not a lock-out: after reinit_count
    agreeing rejected fixes (here with no minimum time) the position is reset from the fixes
    and fusion resumes."""
    f = PoseFilter(PoseFilterParams(reinit_count=4, reinit_after=0.0))
    results = []
    for k in range(200):
        stamp = k * 0.1
        ox = 0.03 * k + (8.0 if k >= 100 else 0.0)  # the wheels' pose jumps at 10 s
        f.predict_odometry(stamp, ox, 0.0, 0.0)
        f.update_yaw(stamp, 0.0, 1e-4)
        if k % 2 == 0:
            results.append((k, f.update_gps(stamp, 0.03 * k, 0.0, [[0.09, 0.0], [0.0, 0.09]])))
    after = [res for k, res in results if k >= 100]
    assert [res.accepted for res in after[:3]] == [False, False, False]
    assert after[3].accepted and after[3].reset
    assert all(res.accepted and not res.reset for res in after[4:])
    assert abs(f.state().x - 0.03 * 199) < 0.2
    assert f.counters().gps_resets == 2  # the first fix and the re-initialisation


def test_a_one_second_multipath_jump_is_never_believed() -> None:
    """Five agreeing fixes 5 m off for 1 s (the realistic preset's jump) stay rejected: a
    re-initialisation needs its run to span reinit_after (5 s) as well."""
    f = PoseFilter()
    results = []
    for k in range(100):
        stamp = k * 0.1
        f.predict_odometry(stamp, 0.03 * k, 0.0, 0.0)
        if k % 2 == 0:
            jump = 5.0 if 40 <= k < 50 else 0.0
            results.append(f.update_gps(stamp, 0.03 * k, jump, [[0.09, 0.0], [0.0, 0.09]]))
    assert [r.accepted for r in results[20:25]] == [False] * 5
    assert all(r.accepted and not r.reset for r in results[25:])
    assert abs(f.state().y) < 0.05
    assert f.counters().gps_resets == 1  # the first fix only


def test_disagreeing_outliers_never_reinitialise() -> None:
    """Consecutive 5 m outliers in different directions stay rejected: no reset."""
    f = PoseFilter(PoseFilterParams(reinit_count=3))
    f.update_gps(0.0, 0.0, 0.0, [[0.09, 0.0], [0.0, 0.09]])
    for k in range(1, 13):
        f.predict_odometry(k * 0.2, 0.0, 0.0, 0.0)
        angle = k * 2.0 * math.pi / 5.0
        res = f.update_gps(k * 0.2, 5.0 * math.cos(angle), 5.0 * math.sin(angle),
                           [[0.09, 0.0], [0.0, 0.09]])
        assert not res.accepted
    assert f.counters().gps_resets == 1
    assert math.hypot(f.state().x, f.state().y) < 1e-9


def test_yaw_update_wraps() -> None:
    """An estimate at 179 deg and a measurement at -179 deg are 2 deg apart, not 358."""
    f = PoseFilter()
    assert f.update_yaw(0.0, math.radians(179.0), 0.01).accepted
    res = f.update_yaw(1.0, math.radians(-179.0), 0.01)
    assert res.accepted and res.mahalanobis_sq < 0.2
    yaw = f.state().yaw
    assert -math.pi <= yaw < math.pi
    assert abs(math.remainder(yaw - math.pi, 2.0 * math.pi)) < math.radians(1.1)
    assert not f.update_yaw(2.0, 0.0, 0.01).accepted  # 180 deg away is gated out


def test_deterministic() -> None:
    """The same inputs give bit-identical states and results."""
    a = run('L', 'gauss', 5, outliers={400: (5.0, 0.0)})
    b = run('L', 'gauss', 5, outliers={400: (5.0, 0.0)})
    assert a.states == b.states
    assert a.results == b.results
    assert a.filt.counters() == b.filt.counters()


def biased_walk(share: float, *, odometry_on: bool = True, seed: int = 7, bias_sigma: float = 0.5,
                white_sigma: float = 0.1, window: int = 0,
                outliers: tuple[int, ...] = ()) -> tuple[PoseFilter, list[float], list[float]]:
    """80 s of a 0.3 m/s L walk from a known start: exact odometry at 20 Hz (modelled as 1 cm
    per metre), IMU yaw at 20 Hz, fixes at 5 Hz whose error is a bias wandering `bias_sigma`
    (Gauss-Markov, 30 s) plus `white_sigma` of white noise, reported as the total (0.26 m^2 by
    default), and a 20 m jump at the fixes numbered in `outliers`. The position errors and
    the bias's, per fix."""
    rng = np.random.default_rng(seed)
    tr = truth('L', 80.0)
    f = PoseFilter(PoseFilterParams(gps_bias_share=share, odom_alpha_trans_trans=1e-4,
                                    gps_share_window=window))
    reported = bias_sigma ** 2 + white_sigma ** 2
    f.start_at(0.0, 0.0, 0.0, 0.05 ** 2)
    bias = rng.normal(0.0, bias_sigma, 2)
    decay = math.exp(-0.2 / 30.0)
    errors, biases = [], []
    for k, stamp in enumerate(tr.t.tolist()):
        if odometry_on:
            f.predict_odometry(stamp, tr.x[k], tr.y[k], tr.yaw[k])
            f.update_yaw(stamp, tr.yaw[k] + rng.normal(0.0, 0.01), 0.01 ** 2)
        if k % GPS_EVERY:
            continue
        bias = decay * bias + bias_sigma * math.sqrt(1.0 - decay * decay) * rng.normal(0.0, 1.0, 2)
        ex, ey = bias + rng.normal(0.0, white_sigma, 2)
        if k // GPS_EVERY in outliers:
            ex += 20.0
        f.update_gps(stamp, tr.x[k] + ex, tr.y[k] + ey, [[reported, 0.0], [0.0, reported]])
        st = f.state()
        errors.append(math.hypot(st.x - tr.x[k], st.y - tr.y[k]))
        biases.append(float(np.hypot(*bias)))
    return f, errors, biases


def test_a_wandering_gps_bias_is_estimated_not_followed() -> None:
    """With odometry and a known heading the bias is two states: the estimate stays on the
    odometry while the fixes wander by the bias; the white model (share 0) follows them."""
    f, errors, biases = biased_walk(0.5)
    _, white_errors, _ = biased_walk(0.0)
    assert rms([e * e for e in errors]) < 0.25 * rms([b * b for b in biases])
    assert rms([e * e for e in white_errors]) > 0.5 * rms([b * b for b in biases])
    assert max(errors) < 0.15
    # the estimated bias is the fixes' offset
    bx, by = f.gps_bias()
    assert math.hypot(bx, by) == pytest.approx(biases[-1], abs=0.15)


@pytest.mark.parametrize(('bias_sigma', 'white_sigma'), [(0.5, 0.17), (0.5, 2.0), (0.0, 0.3),
                                                        (0.5, 0.5)])
def test_the_bias_share_is_estimated_from_pairs_of_fixes(bias_sigma: float,
                                                         white_sigma: float) -> None:
    """With `gps_share_window` the share is 1 - white / reported, the white variance from
    consecutive fixes less the odometry between them: 0.9 for a 0.5 m bias under 0.17 m of
    white noise (the sim's realistic receiver at 0.3 m uniform), 0.06 under 2 m, 0 without a
    bias; whatever the prior."""
    truth_share = bias_sigma ** 2 / (bias_sigma ** 2 + white_sigma ** 2)
    for prior in (0.0, 0.5, 0.9):
        f, _, _ = biased_walk(prior, bias_sigma=bias_sigma, white_sigma=white_sigma, window=500)
        assert f.gps_share() == pytest.approx(truth_share, abs=0.08)


def test_the_estimated_share_starts_from_the_prior_and_ignores_outliers() -> None:
    """Before 20 pairs the prior holds, then the pairs' white variance sets it; a 20 m jump
    is gated out and makes no pair, so the estimate stays what it is without the jump."""
    f = PoseFilter(PoseFilterParams(gps_bias_share=0.7, gps_share_window=100))
    f.start_at(0.0, 0.0, 0.0, 0.01)
    for k in range(21):  # 21 fixes 0.2 m either side of the odometry: 20 pairs
        f.predict_odometry(0.2 * k, 0.06 * k, 0.0, 0.0)
        f.update_yaw(0.2 * k, 0.0, 1e-4)
        assert f.gps_share() == (0.7 if k else 0.0)  # the first fix: the heading unknown yet
        f.update_gps(0.2 * k, 0.06 * k + 0.2 * (-1) ** k, 0.0, [[0.1, 0.0], [0.0, 0.1]])
    # each pair differs by 0.4 m east and 0 north: white variance 0.16 / 2 / 2, share 0.6
    assert f.gps_share() == pytest.approx(0.6, abs=1e-9)
    clean, _, _ = biased_walk(0.5, window=500, seed=3)
    jumped, _, _ = biased_walk(0.5, window=500, seed=3, outliers=(150,))
    assert jumped.counters().gps_rejected >= 1
    # two pairs fewer (the jump's, before and after), never the jump's 400 m^2
    assert jumped.gps_share() == pytest.approx(clean.gps_share(), abs=0.02)
    assert clean.gps_share() > 0.85


@pytest.mark.parametrize('seed', [3, 7, 11])
def test_rejected_fixes_make_no_pair_for_the_share(seed: int) -> None:
    """A 20 m jump every 30th fix (13 of 400, each gated out): the share is that of the same
    walk without them. A jump that paired with the fix before it put a capped square (5.6
    m^2, some 100 times a white one) into the window, and three or four of those in a window of 100
    pairs took the share from 0.95 to 0.8: an outlier made the receiver look white."""
    jumped, _, _ = biased_walk(0.5, window=100, seed=seed, outliers=tuple(range(25, 400, 30)))
    clean, _, _ = biased_walk(0.5, window=100, seed=seed)
    assert jumped.counters().gps_rejected >= 13
    assert jumped.gps_share() == pytest.approx(clean.gps_share(), abs=0.02)


def test_without_the_window_the_share_is_the_prior_throughout() -> None:
    """`gps_share_window` 0 keeps the prior to the last fix, where the window
    estimates another share and so another path."""
    f, errors, _ = biased_walk(0.5)
    g, errors_g, _ = biased_walk(0.5, window=500)
    assert f.gps_share() == 0.5
    assert g.gps_share() > 0.9
    assert errors != errors_g


def test_without_odometry_the_bias_share_changes_nothing() -> None:
    """GPS only: position and bias are one sum, so the fix is white noise whatever the share."""
    a, errors_a, _ = biased_walk(0.5, odometry_on=False)
    _, errors_b, _ = biased_walk(0.0, odometry_on=False)
    assert errors_a == errors_b
    assert a.gps_bias() == (0.0, 0.0)


@pytest.mark.parametrize('rate', [1.0, 5.0])
def test_gps_only_follows_a_walk_and_rejects_a_jump(rate: float) -> None:
    """No odometry: a 0.3 m/s L-shaped walk with 0.3 m fixes is followed, a 5 m jump is not."""
    rng = np.random.default_rng(6)
    f = PoseFilter()
    errors, raw = [], []
    n = round(120.0 * rate)
    jump_at = n // 3
    for k in range(n):
        stamp = k / rate
        d = SPEED * stamp
        tx, ty = (d, 0.0) if d < 18.0 else (18.0, d - 18.0)  # east, then north
        ex, ey = rng.normal(0.0, 0.3, 2)
        jump = 5.0 if k == jump_at else 0.0
        res = f.update_gps(stamp, tx + ex, ty + ey + jump, [[0.09, 0.0], [0.0, 0.09]])
        if k == jump_at:
            assert not res.accepted
            before = errors[-1]
        else:
            errors.append(math.hypot(f.state().x - tx, f.state().y - ty))
            raw.append(math.hypot(ex, ey))
        if k == jump_at + 1:
            assert abs(errors[-1] - before) < 0.5  # the jump did not drag the estimate
    c = f.counters()
    assert c.gps_rejected <= 2 and c.gps_resets == 1  # the first fix
    # following, not smoothing: about the fixes' own error, and no lag building up
    assert rms([e * e for e in errors]) < rms([e * e for e in raw])
    assert max(errors) < 1.0
    assert f.state().initialised


def test_reported_odometry_covariance_is_used_when_consistent() -> None:
    """A driver that propagates its covariance properly: the filter's covariance matches it;
    a driver that publishes a constant one: the default model, as without a covariance."""
    q_body = np.diag([1e-4, 2e-5, 4e-5])
    params = PoseFilterParams(initial_yaw_variance=0.01)
    reported = PoseFilter(params)
    constant = PoseFilter(params)
    none = PoseFilter(params)
    x = y = yaw = 0.0
    p = np.diag([0.0, 0.0, 0.01])
    for k in range(50):
        reported.predict_odometry(k * 0.1, x, y, yaw, p)
        constant.predict_odometry(k * 0.1, x, y, yaw, np.diag([1e-3, 1e-3, 1e-3]))
        none.predict_odometry(k * 0.1, x, y, yaw)
        dx, dy, dyaw = 0.05, 0.002, 0.03
        c, s = math.cos(yaw), math.sin(yaw)
        f_jac = np.array([[1.0, 0.0, -(s * dx + c * dy)], [0.0, 1.0, c * dx - s * dy],
                          [0.0, 0.0, 1.0]])
        g = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p = f_jac @ p @ f_jac.T + g @ q_body @ g.T
        x, y, yaw = x + c * dx - s * dy, y + s * dx + c * dy, yaw + dyaw
    reported.predict_odometry(5.0, x, y, yaw, p)
    constant.predict_odometry(5.0, x, y, yaw, np.diag([1e-3, 1e-3, 1e-3]))
    none.predict_odometry(5.0, x, y, yaw)
    np.testing.assert_allclose(np.array(reported.state().cov), p, rtol=1e-6, atol=1e-12)
    assert constant.state().cov == none.state().cov
    assert constant.state().cov != reported.state().cov


def test_default_odometry_noise_does_not_depend_on_the_rate() -> None:
    """The same 10 m straight path at 10 Hz and at 100 Hz: the same position covariance."""
    covs = []
    for hz in (10, 100):
        f = PoseFilter(PoseFilterParams(initial_yaw_variance=1e-4))
        f.update_gps(0.0, 0.0, 0.0, [[0.01, 0.0], [0.0, 0.01]])
        for k in range(10 * hz + 1):
            f.predict_odometry(k / hz, k / hz, 0.0, 0.0)
        covs.append(np.array(f.state().cov))
    np.testing.assert_allclose(covs[0][:2, :2], covs[1][:2, :2], rtol=0.03)
    assert covs[0][0][0] == pytest.approx(0.01 + 0.004 * 10.0, rel=1e-9)


def test_first_fix_initialises_and_map_from_odom_composes() -> None:
    """Odometry alone is not a map position; the first fix is; odom pose + map_from_odom = state."""
    f = PoseFilter()
    f.predict_odometry(0.0, 2.0, 1.0, 0.5)
    assert not f.state().initialised and f.map_from_odom() is None
    res = f.update_gps(0.1, 10.0, 20.0, [[0.25, 0.01], [0.01, 0.16]])
    assert res == UpdateResult(True, 0.0, True)
    st = f.state()
    assert (st.x, st.y, st.initialised) == (10.0, 20.0, True)
    assert st.cov[0][:2] == (0.25, 0.01) and st.cov[1][:2] == (0.01, 0.16)
    f.predict_odometry(0.2, 3.0, 1.5, 0.9)
    t = f.map_from_odom()
    assert t is not None
    c, s = math.cos(t.yaw), math.sin(t.yaw)
    st = f.state()
    assert (t.x + c * 3.0 - s * 1.5, t.y + s * 3.0 + c * 1.5) == pytest.approx((st.x, st.y))
    assert math.remainder(t.yaw + 0.9 - st.yaw, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert f.position_sigma() == pytest.approx(math.sqrt(max(np.linalg.eigvalsh(
        np.array(st.cov)[:2, :2]))))



@pytest.mark.parametrize(('call', 'match'), [
    (lambda f: f.predict_odometry(1.0, math.nan, 0.0, 0.0), 'finite'),
    (lambda f: f.predict_odometry(1.0, 0.0, 0.0, 0.0, np.diag([1.0, -1.0, 1.0])),
     'positive semi-definite'),
    (lambda f: f.predict_odometry(1.0, 0.0, 0.0, 0.0, [[1, 2, 0], [2, 1, 0], [0, 0, 1]]),
     'positive semi-definite'),
    (lambda f: f.predict_odometry(1.0, 0.0, 0.0, 0.0, [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]),
     'symmetric'),
    (lambda f: f.predict_odometry(1.0, 0.0, 0.0, 0.0, np.eye(2)), '3x3'),
    (lambda f: f.update_gps(1.0, 0.0, 0.0, [[1.0, 0.0], [0.0]]), '2x2'),
    (lambda f: f.update_gps(1.0, 0.0, 0.0, 0.09), '2x2'),
    (lambda f: f.update_gps(1.0, 0.0, 0.0, [[0.0, 0.0], [0.0, 0.0]]), 'positive definite'),
    (lambda f: f.update_gps(1.0, 0.0, math.inf, GOOD2), 'finite'),
    (lambda f: f.update_gps(1.0, 0.0, 0.0, [[math.nan, 0.0], [0.0, 1.0]]), 'finite'),
    (lambda f: f.update_gps(1.0, 'east', 0.0, GOOD2), 'numbers'),
    (lambda f: f.update_yaw(1.0, 0.0, 0.0), 'positive'),
    (lambda f: f.update_yaw(0.5, 0.0, 0.1), 'backwards'),
    (lambda f: f.predict_odometry(0.99, 0.0, 0.0, 0.0), 'backwards'),
    (lambda f: f.update_gps(math.nan, 0.0, 0.0, GOOD2), 'finite'),
])
def test_bad_input_raises_and_changes_nothing(call, match: str) -> None:
    """Bad input raises the named error, which is a CsomError and a ValueError, state intact."""
    f = PoseFilter()
    f.predict_odometry(0.0, 0.0, 0.0, 0.0)
    f.update_gps(1.0, 1.0, 2.0, GOOD2)
    before = (f.state(), f.counters())
    with pytest.raises(PoseFilterError, match=match) as info:
        call(f)
    assert isinstance(info.value, CsomError) and isinstance(info.value, ValueError)
    assert (f.state(), f.counters()) == before
    f.update_gps(1.0, 1.0, 2.0, GOOD2)  # an equal stamp is fine


@pytest.mark.parametrize(('name', 'value'), [
    ('gate_probability', 0.3), ('gate_probability', 1.0), ('reinit_count', 1),
    ('reinit_count', 2.5), ('gps_only_process_noise', 0.0), ('odom_alpha_rot_rot', -1.0),
    ('initial_yaw_variance', math.nan), ('odometry_timeout', True),
])
def test_bad_params_are_refused(name: str, value: object) -> None:
    """Out-of-range parameters raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match=name):
        PoseFilterParams(**{name: value})


def test_gate_thresholds() -> None:
    """p = 0.999 gives the textbook chi-square quantiles for 2 and 1 degrees of freedom."""
    assert chi2_quantile(0.999, 2) == pytest.approx(13.8155, abs=1e-4)
    assert chi2_quantile(0.999, 1) == pytest.approx(10.8276, abs=1e-4)
    assert chi2_quantile(0.95, 1) == pytest.approx(3.8415, abs=1e-4)


def test_fuzz_found_an_odometry_pose_beyond_the_map() -> None:
    """Odometry at y = 1e308 m (found by test_fuzz_msg_parsers.py) overflowed the covariance
    to inf and NaN, and every later estimate was NaN; now it is refused and the filter is
    as before it."""
    f = PoseFilter()
    f.start_at(0.0, 0.0, 0.0, 0.01)
    f.predict_odometry(0.1, 0.0, 0.0, 0.4)
    before = f.state()
    with pytest.raises(PoseFilterError, match='within 1e\\+07 m'):
        f.predict_odometry(0.2, 0.0, 1e308, 0.4)
    f.predict_odometry(0.3, 0.05, 0.0, 0.4)
    after = f.state()
    assert (after.x, after.y) != (before.x, before.y)
    assert all(math.isfinite(v) for v in (after.x, after.y, after.yaw, *sum(after.cov, ())))
