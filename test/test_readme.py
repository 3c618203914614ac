"""The README's Python examples run as written, so the README cannot rot unseen."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from csom_mapper import ConstructiveSOM, NodeClass

README = Path(__file__).resolve().parents[1] / 'README.md'
_BLOCK = re.compile(r'^```python\n(.*?)^```', re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, code) of every ```python block of a Markdown text."""
    return [(text.count('\n', 0, m.start(1)) + 1, m.group(1)) for m in _BLOCK.finditer(text)]


def test_python_blocks_are_found_where_they_are() -> None:
    """The extraction itself: two blocks, their code and their line numbers."""
    text = 'intro\n```python\na = 1\n```\n```sh\nno\n```\n```python\nb = 2\nc = 3\n```\n'
    assert python_blocks(text) == [(3, 'a = 1\n'), (9, 'b = 2\nc = 3\n')]


def test_the_readme_python_runs_and_prints_the_route_to_the_victim(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Every python block, in order, in one namespace (a traceback names README.md and its
    line); the example walks, sees a victim, and prints its route from the entrance."""
    blocks = python_blocks(README.read_text(encoding='utf-8'))
    assert blocks, 'README.md has no python example'
    monkeypatch.chdir(tmp_path)  # the example saves map.json where it runs
    namespace: dict[str, object] = {'__name__': '__readme__'}
    for line, code in blocks:
        exec(compile('\n' * (line - 1) + code, str(README), 'exec'), namespace)
    out = capsys.readouterr().out
    som = namespace.get('som')
    assert isinstance(som, ConstructiveSOM), 'the example names its map som'
    route = som.route_to_victim()
    assert route is not None and route[0] == 0, 'no route from the entrance to a victim'
    assert som.node(route[-1]).kind is NodeClass.VICTIM
    assert len(route) > 2, 'the victim should be reached over the walk, not next to the entrance'
    assert f'route {route}: {som.route_length(route):.2f} m' in out, out
    assert (tmp_path / 'map.json').is_file()
