"""Exceptions of the map formats: a file that cannot be read says what is wrong with it."""

from __future__ import annotations

from csom_mapper.core.errors import CsomError

__all__ = ['MapFileError', 'RouteGraphError']


class MapFileError(CsomError):
    """A map file that cannot be read: malformed, truncated, or of another schema version."""


class RouteGraphError(CsomError):
    """A Nav2 route-graph GeoJSON file that does not have the expected structure."""
