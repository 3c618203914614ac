"""Exceptions of sim_bridge; each message names the problem in words a user can act on."""

from __future__ import annotations

SIMULATOR_MISSING = ("the simulated world needs pybullet, the install's `sim` extra: "
                     "pip install 'csom_mapper[sim]' (make installs it)")
"""What an import of the simulator says on an install without pybullet."""


class SimError(Exception):
    """Base of every error sim_bridge raises on purpose."""


class WorldError(SimError, ValueError):
    """A world (spec or file) that cannot be simulated: missing field, overlap, buried victim."""


class SimConfigError(SimError, ValueError):
    """A simulation or sensor parameter outside its allowed range."""
