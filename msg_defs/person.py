"""The person model: how large a detection may be and still be a person.

A camera detector that sees colour and depth reports anything of a person's colour (the
sim's decoys: grey crates, slabs and drums). What it can also measure is each detection's
size, from the depth of the pixels it found (`span` and `top` of the detection cloud,
msg_defs.pointcloud.EXTENT_FIELDS):

- span (m): the horizontal width of the detection's points across its line of sight (the
  ray from the camera to it), perpendicular to that ray;
- top (m): the height of its highest point above the floor (base_link z; a robot on the
  floor it maps).

`PersonModel.rejection` refuses a detection that is *larger* than a person can be: a span
beyond `max_span` or a top above `max_top`, each with a tolerance (`tolerance` m for depth
noise, plus `pixel_tolerance` pixels' footprint at the detection's range when the camera's
focal length is known: an image measures a size to a pixel, 1.4 cm at 1 m and 6 cm at 4 m
with the sim's camera). It never refuses a detection for being small: a person partly
hidden by rubble or cut by the image's edge shows less of themselves, never more. The
assembler turns a refused detection into no observation and leaves it out of the frame's
sighting, so a victim node there is in view and unseen in that frame (negative evidence,
csom_mapper/core/victims.py), and a decoy that is always refused never makes a node.

An object does not change its size, but a view of it may show only part of it: a crate cut
by the image's edge, a slab seen end-on, measure like a person. So the assembler remembers
where it refused a detection (the map-frame point, projected with the pose and yaw, in
either victim mode) and refuses, for the rest of the run, every later detection within
`memory_radius` of such a point too, whatever its measured size: what was once seen larger
than a person is not one. Without this, the partial views of a decoy (most of its views
that pass the size test are cut by the image's edge, decoys scenario seeds 0-1) keep
adding the support that its whole views take away. The radius (0.5 m) is about the half
length of the largest debris the sim makes (slabs up to 0.6 m, whose detections scatter
over their length) and half the victim insertion distance; a person within it of such
debris is refused too (the sim keeps decoys 1 m from victims), so a real deployment sets it
to the clearance it expects between a person and large debris of their colour, or 0 to
remember nothing. The memory is the session's (a restarted stream keeps it, a restarted
mapper forgets it).

What was seen larger than a person also takes down the victim node it stands near: the
assembler puts the ground points of the frame's too-large detections in the frame's
CameraSighting (`refuted`, with `memory_radius` as its radius), and the SOM makes every
candidate or active victim within that radius of one inactive at once
(csom_mapper/core/victims.py, "Refuted"). Radius 0 turns off the memory and this with it.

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
`person_size_tolerance` 0.05 m, `person_pixel_tolerance` 1 px, `person_memory_radius` 0.5
m, csom_mapper/pipeline/settings.py): the sim's persons, upright cylinders 0.2 m across and
0.25 m tall, measured at most 0.63 px over their true size (pixel rounding; every detection
of the paper world's seed 0). A real deployment sets the size of a real person as the
camera may see one: lying down about 1.9 m long and 0.6 m across, so a span up to 2.0 m;
sitting or kneeling a top up to about 1.0 m (1.9 m if a standing person must be reported);
and the depth camera's error at its range as the tolerance (a stereo camera's 2 % at 2 m is
4 cm). The gate then refuses only what is bigger than any person (a wall, a car, a heap of
debris of skin colour). `person_gate: false` turns it off; a cloud without the span and top
fields (another detector, an old bag) is not gated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from msg_defs.parsers import Detection, Rejection

__all__ = ['DEFAULT_PERSON', 'NOT_A_PERSON', 'PersonModel', 'RefusedPlaces']

#: The rejection reason of a detection larger than a person (msg_defs.parsers.REASONS).
NOT_A_PERSON: Final = 'not_a_person'


@dataclass(frozen=True, slots=True)
class PersonModel:
    """The largest person the detector may see; see the module docstring for each field."""

    max_span: float = 0.2
    max_top: float = 0.25
    tolerance: float = 0.05
    pixel_tolerance: float = 1.0
    memory_radius: float = 0.5

    def __post_init__(self) -> None:
        for name in ('max_span', 'max_top', 'tolerance', 'pixel_tolerance', 'memory_radius'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'person model {name} must be a number >= 0, got {value!r}')

    def slack(self, distance: float, focal_px: float | None) -> float:
        """The tolerance (m) for a detection `distance` m from the camera: `tolerance`, plus
        `pixel_tolerance` pixels' footprint there when the focal length (px) is known."""
        pixels = 0.0 if focal_px is None else self.pixel_tolerance * distance / focal_px
        return self.tolerance + pixels

    def rejection(self, detection: Detection, distance: float,
                  focal_px: float | None = None) -> Rejection | None:
        """Rejection(NOT_A_PERSON) when the detection is larger than a person, else None.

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


class RefusedPlaces:
    """Where detections larger than a person were seen (map-frame ground points), for
    `near`: a grid of cells `radius` wide, so a query looks at 3 x 3 cells. A point within
    radius / 2 of one already kept adds nothing (a decoy seen in a hundred frames is a few
    points); radius 0 keeps nothing."""

    __slots__ = ('_cells', '_radius')

    def __init__(self, radius: float) -> None:
        self._radius = float(radius)
        self._cells: dict[tuple[int, int], list[tuple[float, float]]] = {}

    def __len__(self) -> int:
        return sum(len(v) for v in self._cells.values())

    def _cell(self, point: tuple[float, float]) -> tuple[int, int]:
        return (math.floor(point[0] / self._radius), math.floor(point[1] / self._radius))

    def _within(self, point: tuple[float, float], distance: float) -> bool:
        i, j = self._cell(point)
        return any(math.dist(point, q) <= distance
                   for di in (-1, 0, 1) for dj in (-1, 0, 1)
                   for q in self._cells.get((i + di, j + dj), ()))

    def add(self, point: tuple[float, float]) -> None:
        """Remember a refused detection's point (m)."""
        if self._radius > 0.0 and not self._within(point, self._radius / 2.0):
            self._cells.setdefault(self._cell(point), []).append(point)

    def near(self, point: tuple[float, float]) -> bool:
        """True when a remembered point lies within the radius of `point`."""
        return self._radius > 0.0 and bool(self._cells) and self._within(point, self._radius)


#: The defaults: the sim's persons (see the module docstring).
DEFAULT_PERSON: Final = PersonModel()
