"""The values that define a debris world: boxes (walls, rubble), victims, decoys, the world.

Plain frozen data, imported by everything that builds on a world (generation and files in
`world`, PyBullet bodies in `physics`, the ground truth in `ground_truth`) and importing
none of them. Metres in the map frame (x east, y north, z up; REP 103).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, Literal

__all__ = ['DECOY_SHAPES', 'Box', 'Decoy', 'DecoyShape', 'Vec2', 'Vec3', 'Victim', 'WorldSpec']

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Box:
    """A static box obstacle: centre (m), half extents (m), yaw about z, tilt about its own x.

    Tilt makes a slab lean on the ground (rubble); walls have tilt 0. The orientation is
    Rz(yaw) * Rx(tilt), the same as PyBullet's Euler (roll=tilt, pitch=0, yaw).
    """

    center: Vec3
    half_extents: Vec3
    yaw: float = 0.0
    tilt: float = 0.0

    def footprint_half_extents(self) -> Vec2:
        """Half extents of the box's exact projection onto the floor, in its yawed frame."""
        hx, hy, hz = self.half_extents
        c, s = abs(math.cos(self.tilt)), abs(math.sin(self.tilt))
        return hx, hy * c + hz * s


@dataclass(frozen=True, slots=True)
class Victim:
    """A person, stood in for by a light grey upright cylinder (as in the paper)."""

    x: float
    y: float
    radius: float = 0.1
    height: float = 0.25


DecoyShape = Literal['box', 'cylinder']
DECOY_SHAPES: Final = ('box', 'cylinder')


@dataclass(frozen=True, slots=True)
class Decoy:
    """Debris in the victims' light grey, so the camera's detector takes it for a person.

    `shape` 'box': a Box's centre, half extents, yaw and tilt (a thin tilted box is a slab);
    'cylinder': upright, `half_extents` = (radius, radius, height / 2), no tilt. Sizes are
    free: a decoy is a person-coloured thing, not a person-shaped one.
    """

    shape: DecoyShape
    center: Vec3
    half_extents: Vec3
    yaw: float = 0.0
    tilt: float = 0.0

    @property
    def radius(self) -> float:
        """A cylinder's radius (a box's half extent along its x)."""
        return self.half_extents[0]

    @property
    def height(self) -> float:
        """A cylinder's height (a box's full extent along its own z)."""
        return 2.0 * self.half_extents[2]

    def as_box(self) -> Box:
        """The box of a 'box' decoy (a cylinder's bounding box, for a rough footprint)."""
        return Box(self.center, self.half_extents, self.yaw, self.tilt)

    def footprint_half_extents(self) -> Vec2:
        """Half extents of the floor footprint in the yawed frame (a cylinder's: its radius)."""
        if self.shape == 'cylinder':
            return self.radius, self.radius
        return self.as_box().footprint_half_extents()


@dataclass(frozen=True, slots=True)
class WorldSpec:
    """Everything that defines a world; equal specs give identical simulations.

    `bounds` is (xmin, ymin, xmax, ymax) of the area inside the outer walls' outer faces;
    `cell_size` is the maze's corridor pitch; `path` is the scripted (remotely guided)
    route from the entrance, as waypoints; `decoys` are person-coloured debris (not people).
    """

    name: str
    bounds: tuple[float, float, float, float]
    cell_size: float
    entrance: Vec2
    walls: tuple[Box, ...]
    rubble: tuple[Box, ...] = ()
    victims: tuple[Victim, ...] = ()
    path: tuple[Vec2, ...] = ()
    robot_radius: float = 0.1
    seed: int | None = None
    description: str = field(default='', compare=True)
    decoys: tuple[Decoy, ...] = ()

    @property
    def size(self) -> Vec2:
        """Width and depth of the world in metres."""
        xmin, ymin, xmax, ymax = self.bounds
        return xmax - xmin, ymax - ymin
