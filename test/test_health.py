"""RejectionRate: a rare rejection is normal, a high rate in the window is a warning."""

from __future__ import annotations

import pytest

from csom_mapper.pipeline.health import RejectionRate


def test_one_outlier_in_a_long_run_is_not_a_warning() -> None:
    rate = RejectionRate()
    verdict = None
    for t in range(1000):  # 10 messages a second, one rejected at t = 500 s
        verdict = rate.update(float(t), 10 * t, int(t >= 500))
        assert not verdict.warn
    assert verdict is not None and verdict.text == '0 of 100 messages rejected in the last 10 s'


def test_a_high_rate_warns_while_it_lasts_and_clears_after_the_window() -> None:
    rate = RejectionRate(window_s=10.0, warn_share=0.05, warn_count=3)
    rejected = 0
    for t in range(30):
        rejected += 2 if 10 <= t < 15 else 0  # 2 of 10 a second for 5 s: 20 %
        verdict = rate.update(float(t), 10 * t, rejected)
        assert verdict.warn == (12 <= t < 22), (t, verdict)  # over 5 % of the window


def test_few_rejections_of_few_messages_do_not_warn() -> None:
    rate = RejectionRate(warn_count=3)
    rate.update(0.0, 0, 0)
    assert not rate.update(1.0, 4, 2).warn  # 50 %, but only 2
    assert rate.update(2.0, 8, 3).warn


def test_a_reset_starts_the_window_again() -> None:
    rate = RejectionRate()
    rate.update(0.0, 0, 0)
    assert rate.update(1.0, 100, 50).warn
    verdict = rate.update(2.0, 10, 0)  # the counts were reset
    assert not verdict.warn and verdict.received == 0


@pytest.mark.parametrize(('kwargs', 'match'), [({'window_s': 0.0}, 'window_s'),
                                               ({'warn_share': 1.0}, 'warn_share'),
                                               ({'warn_count': 0}, 'warn_count')])
def test_bad_settings_are_refused(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RejectionRate(**kwargs)  # type: ignore[arg-type]
