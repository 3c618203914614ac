"""Fuzz: mutated world files and random YAML into the world loader: a world or WorldError."""

from __future__ import annotations

from typing import Any

import pytest
from fuzz_strategies import fuzz, mutated
from hypothesis import example, given
from hypothesis import strategies as st

from sim_bridge.errors import WorldError
from sim_bridge.world import load_world, world_from_dict, world_to_dict

pytestmark = pytest.mark.slow

PAPER = world_to_dict(load_world('paper'))


@fuzz(60)
@given(mutated(PAPER))
def test_mutated_world_files_load_or_raise_world_error(doc: Any) -> None:
    """The paper world with values replaced, keys dropped or added: a world, or WorldError."""
    try:
        spec = world_from_dict(doc)
    except WorldError:
        return
    assert world_from_dict(world_to_dict(spec)) == spec


@fuzz(30)
@given(st.one_of(st.text(max_size=120), st.binary(max_size=120).map(lambda b: b.decode('latin-1'))))
@example('[' * 100_000)
@example('format: csom_world\nversion: 1\nbounds: !!python/object/apply:os.system ["true"]\n')
def test_random_yaml_into_load_world(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    """Any text in a world file: WorldError (PyYAML's python tags included: never run)."""
    path = tmp_path_factory.mktemp('world') / 'world.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(WorldError):
        load_world(path)

