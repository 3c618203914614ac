"""Exceptions of the CSOM core; each says what is wrong in words a user can act on."""

from __future__ import annotations

__all__ = ['CsomError', 'ObservationError', 'VictimError']


class CsomError(Exception):
    """Base of every error the package raises on purpose (every layer's errors derive from it)."""


class ObservationError(CsomError, ValueError):
    """An observation that must not reach the map (NaN position, confidence outside [0, 1], ...)."""


class VictimError(CsomError, ValueError):
    """A victim command or record that does not apply (no such node, a waypoint, an unknown
    command or state)."""
