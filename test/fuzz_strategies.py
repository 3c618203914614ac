"""Hypothesis strategies the fuzz tests share: awkward numbers, any JSON value, a document
mutated in place, and the settings that keep every fuzz test bounded and deterministic."""

from __future__ import annotations

import copy
import math
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: Floats that break arithmetic: NaN, infinities, the extremes, subnormals, float32's edge.
AWKWARD_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 1.7976931348623157e308,
                  5e-324, -5e-324, 3.4028234663852886e38, 3.5e38, 1e16, -1e9)
#: Integers past every fixed width (and past float: 10**400 does not convert).
AWKWARD_INTS = (0, -1, 1, 2**31, -(2**31) - 1, 2**32, 2**63, -(2**63) - 1, 2**64, 10**400)


def fuzz(max_examples: int) -> settings:
    """Bounded, derandomized settings (no example database): the same cases on every run."""
    return settings(max_examples=max_examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def floats() -> st.SearchStrategy[float]:
    """Any float, the awkward ones often."""
    return st.one_of(st.sampled_from(AWKWARD_FLOATS), st.floats())


def ints() -> st.SearchStrategy[int]:
    """Any integer, the awkward ones often."""
    return st.one_of(st.sampled_from(AWKWARD_INTS), st.integers())


def numbers() -> st.SearchStrategy[float | int]:
    """An int or a float."""
    return st.one_of(floats(), ints())


def awkward() -> st.SearchStrategy[Any]:
    """A value of a kind loaders forget: extreme numbers, a bool for a number, an empty or
    unhashable container where a scalar belongs, None, a long string."""
    return st.sampled_from((*AWKWARD_FLOATS, *AWKWARD_INTS, True, False, None, '', 'x' * 300,
                            [], {}, [[]], [None], {'': None}))


def scalars() -> st.SearchStrategy[Any]:
    """A JSON scalar (NaN and Infinity included: Python's json reads and writes them)."""
    return st.one_of(st.none(), st.booleans(), numbers(), st.text(max_size=6))


def json_values(max_leaves: int = 12) -> st.SearchStrategy[Any]:
    """Any JSON document: scalars, lists and objects nested a few levels."""
    return st.recursive(
        scalars(),
        lambda inner: st.one_of(st.lists(inner, max_size=4),
                                st.dictionaries(st.text(max_size=6), inner, max_size=4)),
        max_leaves=max_leaves)


@st.composite
def mutated(draw: st.DrawFn, doc: Any, max_mutations: int = 3) -> Any:
    """A deep copy of `doc` with 1..max_mutations edits: half of them to one of its values
    (every value as likely as any other, numbers mostly by awkward numbers), half to its
    structure (a value replaced, a key or item deleted, a key added, an item duplicated)."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, max_mutations))):
        leaves = list(_leaves(doc))
        if leaves and draw(st.booleans()):
            parent, key = draw(st.sampled_from(leaves))
            parent[key] = draw(_replacement(parent[key]))
        else:
            doc = _mutate(draw, doc)
    return doc


def _leaves(node: Any) -> Any:
    """(container, key) of every scalar inside `node`."""
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for key, child in items:
        if isinstance(child, dict | list):
            yield from _leaves(child)
        else:
            yield node, key


def _replacement(old: Any) -> st.SearchStrategy[Any]:
    """What replaces a value: for a number another number, for anything something awkward."""
    number = isinstance(old, int | float) and not isinstance(old, bool)
    return st.one_of(awkward(), numbers() if number else json_values())


def _mutate(draw: st.DrawFn, node: Any) -> Any:
    """One edit, most often deep inside (a leaf value), sometimes to a container itself."""
    if not isinstance(node, dict | list) or not node:
        return draw(json_values())
    keys: list[Any] = list(node) if isinstance(node, dict) else list(range(len(node)))
    deep = [k for k in keys if isinstance(node[k], dict | list) and node[k]]
    if deep and draw(st.integers(0, 3)) > 0:  # down into a nested object or list
        key = draw(st.sampled_from(deep))
        node[key] = _mutate(draw, node[key])
        return node
    key = draw(st.sampled_from(keys))
    child = node[key]
    op = draw(st.sampled_from(('replace', 'replace', 'replace', 'delete', 'add', 'duplicate')))
    if op == 'replace':
        node[key] = draw(_replacement(child))
    elif op == 'delete':
        del node[key]
    elif op == 'add':
        if isinstance(node, dict):
            node[draw(st.text(max_size=6))] = draw(json_values())
        else:
            node.insert(key, draw(json_values()))
    elif isinstance(node, dict):  # duplicate: a sibling's value under this key
        node[key] = copy.deepcopy(node[draw(st.sampled_from(keys))])
    else:
        node.insert(key, copy.deepcopy(child))
    return node
