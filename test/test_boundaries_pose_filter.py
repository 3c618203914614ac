"""The pose filter's GPS gate at its boundary (csom_mapper.pipeline.pose_filter): a fix whose
squared Mahalanobis distance lies just past the chi-square gate is rejected and counted, one
just inside it is fused."""

from __future__ import annotations

import math

import pytest

from csom_mapper.pipeline.pose_filter import PoseFilter, chi2_quantile

#: The start's variance and the fix's (m^2 per axis): S = 0.2 I, so d^2 = jump^2 / 0.2.
VARIANCE = 0.1
FIX_COV = [[VARIANCE, 0.0], [0.0, VARIANCE]]
GATE = chi2_quantile(0.999, 2)  # the default gate_probability, 2 degrees of freedom: 13.82


def started() -> PoseFilter:
    """A filter with the default parameters, started at the origin at t = 0."""
    f = PoseFilter()
    f.start_at(0.0, 0.0, 0.0, VARIANCE)
    return f


def jump_for(d2: float) -> float:
    """The east jump (m) of a fix at t = 0 whose squared Mahalanobis distance is d2."""
    return math.sqrt(d2 * 2.0 * VARIANCE)


@pytest.mark.parametrize('jump', [2.0, jump_for(1.05 * GATE), jump_for(1.9 * GATE)])
def test_a_fix_just_beyond_the_gate_is_rejected_and_counted(jump: float) -> None:
    """A fix with d^2 past the gate (2 m: d^2 20 > 13.82, below twice the gate) is rejected."""
    f = started()
    result = f.update_gps(0.0, jump, 0.0, FIX_COV)
    assert GATE < result.mahalanobis_sq < 2.0 * GATE
    assert result.mahalanobis_sq == pytest.approx(jump * jump / (2.0 * VARIANCE))
    assert not result.accepted and not result.reset, result
    counters = f.counters()
    assert (counters.gps_accepted, counters.gps_rejected, counters.gps_resets) == (0, 1, 0)
    state = f.state()
    assert (state.x, state.y) == (0.0, 0.0)  # the rejected fix moved nothing


@pytest.mark.parametrize('jump', [1.5, jump_for(0.95 * GATE)])
def test_a_fix_inside_the_gate_is_accepted(jump: float) -> None:
    """A fix with d^2 within the gate (1.5 m: d^2 11.25 <= 13.82) is fused: half way there."""
    f = started()
    result = f.update_gps(0.0, jump, 0.0, FIX_COV)
    assert result.mahalanobis_sq <= GATE
    assert result.accepted and not result.reset, result
    counters = f.counters()
    assert (counters.gps_accepted, counters.gps_rejected, counters.gps_resets) == (1, 0, 0)
    assert f.state().x == pytest.approx(jump / 2.0)  # equal variances: the mean of the two
