"""Exceptions of the CSOM core; each says what is wrong in words a user can act on."""

from __future__ import annotations


class CsomError(Exception):
    """Base of every error the core raises on purpose."""


class ObservationError(CsomError, ValueError):
    """An observation that must not reach the map (NaN position, confidence outside [0, 1], ...)."""


class MapFileError(CsomError):
    """A map file that cannot be read: malformed, truncated, or of another schema version."""


class RouteGraphError(CsomError):
    """A Nav2 route-graph GeoJSON file that does not have the expected structure."""


class BagError(CsomError):
    """A rosbag2 recording that cannot be read or written: missing, truncated, corrupt, misused."""
