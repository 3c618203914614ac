"""The Python examples of the README and the docs pages run as written, so they cannot rot
unseen."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from csom_mapper import ConstructiveSOM, NodeClass

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
#: The pages whose examples run: the README and every page under docs/.
PAGES = [README, *sorted((REPO / 'docs').glob('*.md'))]
_BLOCK = re.compile(r'^```python\n(.*?)^```', re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, code) of every ```python block of a Markdown text."""
    return [(text.count('\n', 0, m.start(1)) + 1, m.group(1)) for m in _BLOCK.finditer(text)]


def pages_with_python() -> list[Path]:
    """The pages that hold at least one python block."""
    return [page for page in PAGES if python_blocks(page.read_text(encoding='utf-8'))]


def test_python_blocks_are_found_where_they_are() -> None:
    """The extraction itself: two blocks, their code and their line numbers."""
    text = 'intro\n```python\na = 1\n```\n```sh\nno\n```\n```python\nb = 2\nc = 3\n```\n'
    assert python_blocks(text) == [(3, 'a = 1\n'), (9, 'b = 2\nc = 3\n')]


def test_the_readme_and_a_docs_page_have_examples() -> None:
    """The README keeps its example, and the docs' examples are found where they live."""
    found = pages_with_python()
    assert README in found, 'README.md has no python example'
    assert any(page.parent.name == 'docs' for page in found), 'no docs page has an example'


@pytest.mark.parametrize('page', pages_with_python(), ids=lambda p: str(p.relative_to(REPO)))
def test_the_python_of_every_page_runs(
        page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Every python block of a page, in order, in one namespace (a traceback names the page
    and its line). The README's example walks, sees a victim, and prints its route from the
    entrance."""
    monkeypatch.chdir(tmp_path)  # an example may save files where it runs (map.json)
    namespace: dict[str, object] = {'__name__': '__docs__'}
    for line, code in python_blocks(page.read_text(encoding='utf-8')):
        exec(compile('\n' * (line - 1) + code, str(page), 'exec'), namespace)
    if page != README:
        return
    out = capsys.readouterr().out
    som = namespace.get('som')
    assert isinstance(som, ConstructiveSOM), 'the example names its map som'
    route = som.route_to_victim()
    assert route is not None and route[0] == 0, 'no route from the entrance to a victim'
    assert som.node(route[-1]).kind is NodeClass.VICTIM
    assert len(route) > 2, 'the victim should be reached over the walk, not next to the entrance'
    assert f'route {route}: {som.route_length(route):.2f} m' in out, out
    assert (tmp_path / 'map.json').is_file()
