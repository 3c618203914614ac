"""Exceptions of the CSOM core; each says what is wrong in words a user can act on."""

from __future__ import annotations

__all__ = ['CsomError', 'ObservationError']


class CsomError(Exception):
    """Base of every error the package raises on purpose (every layer's errors derive from it)."""


class ObservationError(CsomError, ValueError):
    """An observation that must not reach the map (NaN position, confidence outside [0, 1], ...)."""
