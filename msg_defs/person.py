"""The person model: how large a detection may be and still be a person.

A camera detector that sees colour and depth reports anything of a person's colour (the
sim's decoys: grey crates, slabs and drums). What it can also measure is each detection's
size, from the depth of the pixels it found (`span` and `top` of the detection cloud,
msg_defs.pointcloud.EXTENT_FIELDS):

- span (m): the horizontal width of the detection's points across its line of sight (the
  ray from the camera to it), perpendicular to that ray;
- top (m): the height of its highest point above the floor (base_link z; a robot on the
  floor it maps).

`PersonModel.rejection` is the one-view test: a span beyond `max_span` or a top above
`max_top`, each with a tolerance (`tolerance` m for depth noise, plus `pixel_tolerance`
pixels' footprint at the detection's range when the camera's focal length is known: an image
measures a size to a pixel, 1.4 cm at 1 m and 6 cm at 4 m with the sim's camera), measures
the detection larger than a person in that view. It never calls a detection too large for
being small: a person partly hidden by rubble or cut by the image's edge shows less of
themselves, never more.

Size evidence. No single view decides. `PersonModel.evidence` turns each view's size into
a bounded log-odds for a person, weighed by what the view is worth:

- the expected error of a size measured `d` m off is e = tolerance + pixel_tolerance * d /
  focal (the slack above), and what a person may measure is their size plus that pixel
  footprint (pixel rounding); the view's `excess` is (size - max - footprint) / e for the
  span and the top, the larger of the two (<= 0: a person's size);
- a view larger than a person (excess > 0) counts against one by min(evidence_cap, excess)
  times its weight, the detector's confidence squared: a detection of few pixels (far, small
  in the image, a person merged with an object beside them) has an unreliable extent, and
  the more so the fewer its pixels. The image's edge does not lessen it: a view cut by the
  edge only measures smaller;
- a view of a person's size counts for one by its weight (one unit: the most a view
  can say for a person), the confidence times min(1, edge / edge_margin), `edge` being
  the pixels between the detection's extent (its point's image column, plus and minus half
  its span) and the nearer side edge of the image: a view that touches the edge may be
  cut, and a cut view of a large object measures like a person, so it says nothing. How
  far below a person's size it measures adds nothing: a measured size is a lower bound of
  the object's (pixel centres lie on it), so a size at or below a person's is what a person
  shows seen whole and what anything larger shows seen in part (a crate end-on, half behind
  rubble); only a size beyond a person's, which no person shows, grows with its excess.

`SizeMemory` keeps the evidence of the run by place (map-frame ground points, the view
projected with the pose and yaw in either victim mode): a view adds to the place within
memory_radius / 2 of it (else starts one), a place's log-odds is bounded above by
`evidence_max` (however many person-sized views a face of a crate gives, a few clear views
of its whole length outweigh them), and a detection is judged by the log-odds of every place
within `memory_radius` of it, its own view included. A detection whose places' log-odds is
below 0 gives no observation, is counted as Rejection('not_a_person') and is left out of the
frame's sighting, so a victim node there is in view and unseen in that frame (negative
evidence, csom_mapper/core/victims.py); the others are persons. A decoy whose whole views
are refused never makes a node; a person first seen far and obliquely, few pixels merged
with something beside them widening their span, is refused at first, and the clear views
from close by outweigh those few-pixel views at once. Without a pose or yaw (no place to
keep) each view stands alone.

The refute rule: a detection refused here (its place's evidence is against a person) that
this view alone measures larger than a person (`rejection`) takes down the victim nodes near
it, so a place seen as a person more, in these weighed and bounded terms, than as a
non-person is never refuted: the assembler puts its ground point in the frame's
CameraSighting (`refuted`, with `memory_radius` as its radius), and the SOM makes every
candidate or active victim within that radius of one inactive, support 0
(csom_mapper/core/victims.py, "Refuted"). Such a node, or one negative evidence made
inactive, comes back as soon as the detections there count again (a detection revives an
inactive node); only the operator's discard is final. Radius 0 keeps no places (each view
alone) and refutes nothing. The memory is the session's (a restarted stream keeps it, a
restarted mapper forgets it).

Why the cloud carries a size, when the camera detector itself is left as it was (it sees
decoys as it sees people). The detector still reports what it did: every grey blob,
with the same x, y, z and confidence to the bit (test/test_sim_odometry.py keeps their
digest), decoys included. What is new is two more numbers per detection, measured from the
depth of the blob's own pixels. Without them the mapper cannot tell a decoy from a person:
the detector reports a decoy in every frame that sees it, so negative evidence never fires
(the victim states alone left 5.0 false victims per decoys world); a size from the
confidence and the range overlaps between the two (the confidence saturates at 1 within
about 1 m, and a partial view is smaller); and so do the geometry of repeated views, the
spread of the detections on one object and the shift of their centre between views from
different sides (measured in docs/evaluation.md, Decoys: 4 of 50 decoys spread no more than a
person, and most persons and many decoys are seen from one side only). A real robot's
detector that sees depth
has the size: ROS's own 3-D detection message, vision_msgs/Detection3D, carries one
(BoundingBox3D.size), of which span and top are two numbers. A detector without them sends
only the four fields (x, y, z, confidence) and is not gated.

Defaults (the settings `person_max_span` 0.2 m, `person_max_top` 0.25 m,
`person_size_tolerance` 0.05 m, `person_pixel_tolerance` 1 px, `person_memory_radius` 0.5 m,
`person_evidence_cap` 3, `person_evidence_max` 4, `person_edge_margin` 4 px;
csom_mapper/pipeline/settings.py): the sim's persons, upright cylinders 0.2 m across and
0.25 m tall, measured at most 0.63 px over their true size (pixel rounding; every detection
of the paper world's seed 0). The radius (0.5 m) is about the half length of the largest
debris the sim makes (slabs up to 0.6 m, whose detections scatter over their length) and
half the victim insertion distance; the sim keeps decoys 1 m from victims. The evidence
figures come from every detection of the cluttered scenario's seeds 0-3 and the decoys
scenario's seeds 0-9 at 0.3 m GPS, each labelled by the object it lies on: a clear view of a
person 1 m ahead gives its weight, up to 1, a whole view of a crate 1 m ahead -3 (the cap),
a person's far views merged with grey farther back (0.6 m spans 2.2-2.5 m off, confidence
0.25) -0.19; a box decoy seen end-on gave 20 person-sized views before 5 of its whole length,
which the bound of 4 lets win; most person-sized views of decoys touch the image's edge or
lie within a few pixels of it (a crate sweeping into or out of the view), while a person's
clear views lie well inside. A person-sized view counts one unit, not more the smaller it
measures: a crate 0.32 m long seen end-on from 0.5-3 m (cluttered seed 5) measured 0.16-0.22
m across and 0.18 m high, and counted 1.3-1.9 a view as 1 - excess, more than a person's own
clear views (1.1-1.5, their top at the limit); one such view after its whole views brought
its refuted node back. The sim's detector measures each blob on its own object's points
(sim_bridge.sensors.object_pixels), so a person does not measure larger for the grey
objects behind them. A real deployment sets the size of a real
person as the camera may see one: lying down about 1.9 m long and 0.6 m across, so a span up
to 2.0 m; sitting or kneeling a top up to about 1.0 m (1.9 m if a standing person must be
reported); and the depth camera's error at its range as the tolerance (a stereo camera's 2 %
at 2 m is 4 cm). The gate then refuses only what is bigger than any person (a wall, a car, a
heap of debris of skin colour). `person_gate: false` turns it off; a cloud without the span
and top fields (another detector, an old bag) is not gated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, NamedTuple

from msg_defs.parsers import Detection, Rejection

__all__ = ['DEFAULT_PERSON', 'NOT_A_PERSON', 'PersonModel', 'SizeEvidence', 'SizeMemory']

#: The rejection reason of a detection larger than a person (msg_defs.parsers.REASONS).
NOT_A_PERSON: Final = 'not_a_person'


class SizeEvidence(NamedTuple):
    """What one detection's measured size says (`PersonModel.evidence`): `excess` is its
    size beyond a person's in units of its expected error (<= 0: a person's size), `weight`
    its quality in [0, 1] and `amount` the log-odds it adds for a person (< 0: against)."""

    excess: float
    weight: float
    amount: float


@dataclass(frozen=True, slots=True)
class PersonModel:
    """The largest person the detector may see, and how much one view of a size counts; see
    the module docstring for each field."""

    max_span: float = 0.2
    max_top: float = 0.25
    tolerance: float = 0.05
    pixel_tolerance: float = 1.0
    memory_radius: float = 0.5
    evidence_cap: float = 3.0
    evidence_max: float = 4.0
    edge_margin: float = 4.0

    def __post_init__(self) -> None:
        for name in ('max_span', 'max_top', 'tolerance', 'pixel_tolerance', 'memory_radius',
                     'evidence_cap', 'evidence_max', 'edge_margin'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'person model {name} must be a number >= 0, got {value!r}')

    def footprint(self, distance: float, focal_px: float | None) -> float:
        """`pixel_tolerance` pixels' footprint (m) `distance` m from the camera (0 without a
        focal length): what pixel rounding may add to a size measured there."""
        return 0.0 if focal_px is None else self.pixel_tolerance * distance / focal_px

    def slack(self, distance: float, focal_px: float | None) -> float:
        """The tolerance (m) for a detection `distance` m from the camera: `tolerance`, plus
        `pixel_tolerance` pixels' footprint there when the focal length (px) is known. It is
        also a size measurement's expected error there."""
        return self.tolerance + self.footprint(distance, focal_px)

    def rejection(self, detection: Detection, distance: float,
                  focal_px: float | None = None) -> Rejection | None:
        """Rejection(NOT_A_PERSON) when this one view measures the detection larger than a
        person (beyond max + slack), else None.

        `distance` (m) is the detection's distance from the camera and `focal_px` the
        camera's focal length (px, None before a CameraInfo), for the pixel tolerance. A
        detection without a measured span or top passes on that measure.
        """
        slack = self.slack(distance, focal_px)
        span, top = detection.span, detection.top
        if span is not None and span > self.max_span + slack:
            return Rejection(NOT_A_PERSON, f'span {span:.3f} m > {self.max_span:g} + '
                             f'{slack:.3f} m at {distance:.2f} m')
        if top is not None and top > self.max_top + slack:
            return Rejection(NOT_A_PERSON, f'top {top:.3f} m > {self.max_top:g} + '
                             f'{slack:.3f} m at {distance:.2f} m')
        return None

    def evidence(self, detection: Detection, distance: float, focal_px: float | None = None,
                 edge_px: float = math.inf) -> SizeEvidence:
        """What this view of the detection's size says for or against a person (see the
        module docstring, "Size evidence"): `distance` m from the camera, `focal_px` its
        focal length (None: unknown), `edge_px` the pixels between the detection's extent
        and the nearer side edge of the image (<= 0: cut by it; inf: unknown)."""
        footprint = self.footprint(distance, focal_px)
        error = self.tolerance + footprint
        excess: float | None = None
        for size, largest in ((detection.span, self.max_span), (detection.top, self.max_top)):
            if size is not None:
                beyond = size - largest - footprint
                ratio = beyond / error if error > 0.0 else math.copysign(
                    math.inf if beyond else 0.0, beyond)
                excess = ratio if excess is None else max(excess, ratio)
        if excess is None:
            return SizeEvidence(0.0, 0.0, 0.0)  # nothing measured
        confidence = min(1.0, max(0.0, detection.confidence))
        if excess > 0.0:
            weight = confidence * confidence
            amount = -weight * min(self.evidence_cap, excess)
        else:
            margin = self.edge_margin
            weight = confidence * (1.0 if margin == 0.0 else min(1.0, max(0.0, edge_px / margin)))
            amount = weight
        return SizeEvidence(excess, weight, amount)


class SizeMemory:
    """The size evidence of the run, by place (map-frame ground points): each view adds to the
    place within radius / 2 of it (else it starts a new one), and `add` answers with the
    evidence of every place within `radius` of the view. A grid of cells `radius` wide, so a
    query looks at 3 x 3 cells; radius 0 remembers nothing (each view stands alone)."""

    __slots__ = ('_cells', '_most', '_radius')

    def __init__(self, radius: float, most: float = math.inf) -> None:
        self._radius = float(radius)
        self._most = float(most)
        # cell -> places: [x, y, log-odds]
        self._cells: dict[tuple[int, int], list[list[float]]] = {}

    def __len__(self) -> int:
        return sum(len(v) for v in self._cells.values())

    def _cell(self, point: tuple[float, float]) -> tuple[int, int]:
        return (math.floor(point[0] / self._radius), math.floor(point[1] / self._radius))

    def _near(self, point: tuple[float, float], distance: float) -> list[list[float]]:
        i, j = self._cell(point)
        return [q for di in (-1, 0, 1) for dj in (-1, 0, 1)
                for q in self._cells.get((i + di, j + dj), ())
                if math.dist(point, (q[0], q[1])) <= distance]

    def add(self, point: tuple[float, float], seen: SizeEvidence) -> float:
        """Add one view's evidence at `point` (m); the log-odds for a person of every place
        within the radius of `point`, this view's included. A point too far out for a grid
        cell (a pose near the float range's end) stands alone."""
        if self._radius <= 0.0 or not all(math.isfinite(v / self._radius) for v in point):
            return seen.amount
        places = self._near(point, self._radius / 2.0)
        if places:
            place = min(places, key=lambda q: math.dist(point, (q[0], q[1])))
        else:
            place = [point[0], point[1], 0.0]
            self._cells.setdefault(self._cell(point), []).append(place)
        place[2] = min(self._most, place[2] + seen.amount)
        return sum(q[2] for q in self._near(point, self._radius))


#: The defaults: the sim's persons (see the module docstring).
DEFAULT_PERSON: Final = PersonModel()
