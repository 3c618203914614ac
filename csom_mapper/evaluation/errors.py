"""Exceptions of the evaluation; each message says what to change."""

from __future__ import annotations

from csom_mapper.core.errors import CsomError


class EvalError(CsomError, ValueError):
    """An evaluation that cannot run as asked: unknown scenario, bad seed list, bad option."""
