"""Exceptions of the rosbag2 layer."""

from __future__ import annotations

from csom_mapper.core.errors import CsomError

__all__ = ['BagError']


class BagError(CsomError):
    """A rosbag2 recording that cannot be read or written: missing, truncated, corrupt, misused."""
