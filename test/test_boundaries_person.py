"""The person model's size gate at its limit (msg_defs.person): a span or top exactly at the
limit (max + slack) passes, the next float beyond it is refused as not a person."""

from __future__ import annotations

import math

import pytest

from msg_defs.parsers import Detection
from msg_defs.person import DEFAULT_PERSON, NOT_A_PERSON, PersonModel

#: The sim camera's focal length (px): 80 px across 60 degrees.
F = 40.0 / math.tan(math.radians(30.0))
#: Limits whose sums are exact in binary: 0.25 + 0.25 = 0.5 and 0.5 + 0.25 = 0.75.
EXACT = PersonModel(max_span=0.25, max_top=0.5, tolerance=0.25, pixel_tolerance=1.0)
CASES = [(DEFAULT_PERSON, 1.0, None), (DEFAULT_PERSON, 1.0, F), (DEFAULT_PERSON, 3.7, F),
         (EXACT, 2.0, None)]


def sized(span: float | None = None, top: float | None = None) -> Detection:
    """A detection 1 m ahead with this measured span and top (m)."""
    return Detection(1.0, 0.0, 0.1, 0.9, span, top)


@pytest.mark.parametrize(('model', 'distance', 'focal'), CASES)
def test_a_span_exactly_at_the_limit_is_a_person(model: PersonModel, distance: float,
                                                 focal: float | None) -> None:
    """Span == max_span + slack passes (only a span larger than that is refused)."""
    limit = model.max_span + model.slack(distance, focal)
    assert model.rejection(sized(span=limit), distance, focal) is None


@pytest.mark.parametrize(('model', 'distance', 'focal'), CASES)
def test_a_span_just_beyond_the_limit_is_not_a_person(model: PersonModel, distance: float,
                                                      focal: float | None) -> None:
    """The next float above max_span + slack is refused as not_a_person."""
    beyond = math.nextafter(model.max_span + model.slack(distance, focal), math.inf)
    rejection = model.rejection(sized(span=beyond), distance, focal)
    assert rejection is not None and rejection.reason == NOT_A_PERSON
    assert rejection.detail.startswith('span ')


def test_the_default_span_limit_is_a_quarter_metre_without_a_focal_length() -> None:
    """With the defaults and no CameraInfo the span limit is 0.2 + 0.05 = 0.25 m exactly."""
    assert DEFAULT_PERSON.rejection(sized(span=0.25), 1.0) is None
    assert DEFAULT_PERSON.rejection(sized(span=math.nextafter(0.25, 1.0)), 1.0) is not None
    assert EXACT.rejection(sized(span=0.5), 2.0) is None
    assert EXACT.rejection(sized(span=math.nextafter(0.5, 1.0)), 2.0) is not None


@pytest.mark.parametrize(('model', 'distance', 'focal'), CASES)
def test_a_top_at_the_limit_passes_and_just_beyond_it_is_refused(
        model: PersonModel, distance: float, focal: float | None) -> None:
    """Top == max_top + slack passes; the next float above it is refused."""
    limit = model.max_top + model.slack(distance, focal)
    assert model.rejection(sized(top=limit), distance, focal) is None
    beyond = model.rejection(sized(top=math.nextafter(limit, math.inf)), distance, focal)
    assert beyond is not None and beyond.reason == NOT_A_PERSON
    assert beyond.detail.startswith('top ')
