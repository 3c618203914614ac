"""The layers of docs/architecture.md hold: every import points down, rclpy stays in the ROS layer,
and no modules import each other (in a circle of any length).

Reads the source (AST), so a forbidden import fails here even when no test runs that code path.
"""

from __future__ import annotations

import ast
import itertools
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('csom_mapper', 'msg_defs', 'sim_bridge')

#: What each layer (a module-name prefix) may import of the project, besides itself.
ALLOWED: dict[str, tuple[str, ...]] = {
    'csom_mapper.core': (),
    'csom_mapper.formats': ('csom_mapper.core',),
    # msg_defs for our interface packages' definitions (msg_defs.interface_defs)
    'csom_mapper.bags': ('csom_mapper.core', 'csom_mapper.formats', 'msg_defs'),
    'msg_defs': ('csom_mapper.core',),
    'sim_bridge': ('csom_mapper.core', 'csom_mapper.formats'),
    'csom_mapper.pipeline': ('csom_mapper.core', 'csom_mapper.formats', 'csom_mapper.bags',
                             'msg_defs', 'sim_bridge'),
    'csom_mapper.evaluation': ('csom_mapper.core', 'csom_mapper.formats', 'csom_mapper.bags',
                               'csom_mapper.pipeline', 'msg_defs', 'sim_bridge'),
    'csom_mapper.view': ('csom_mapper.core', 'csom_mapper.formats', 'msg_defs'),
    'csom_mapper.ros': ('csom_mapper.core', 'csom_mapper.formats', 'csom_mapper.bags',
                        'csom_mapper.pipeline', 'msg_defs', 'csom_mapper.view'),
    'sim_bridge.sim_node': ('csom_mapper.core', 'csom_mapper.ros', 'msg_defs', 'sim_bridge'),
    # the sim's radio between the robots and their base: a node, as sim_node
    'sim_bridge.team_relay': ('csom_mapper.core', 'csom_mapper.formats', 'csom_mapper.ros',
                              'msg_defs', 'sim_bridge'),
    'csom_mapper.cli': ('csom_mapper', 'msg_defs', 'sim_bridge'),
    'csom_mapper.benchmarks': ('csom_mapper', 'msg_defs', 'sim_bridge'),  # like cli: anything
    'csom_mapper': ('csom_mapper.core', 'csom_mapper.formats'),  # the package's re-exports
}
#: Only these may import rclpy (the ROS layer and the sim's node module).
RCLPY_ALLOWED = ('csom_mapper.ros', 'sim_bridge.sim_node', 'sim_bridge.team_relay')
#: Third-party modules the core may use.
CORE_THIRD_PARTY = ('numpy', 'scipy')


def _modules() -> Iterator[tuple[str, Path]]:
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob('*.py')):
            parts = list(path.relative_to(ROOT).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            yield '.'.join(parts), path


def _imports(path: Path) -> Iterator[tuple[int, str]]:
    """(line, absolute module name) of every import in the file, at any depth."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f'{path}:{node.lineno}: relative import'
            assert node.module is not None
            yield node.lineno, node.module


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + '.')


def _layer(module: str) -> str:
    """The most specific layer prefix a module belongs to."""
    return max((p for p in ALLOWED if _within(module, p)), key=len)


def _violations() -> list[str]:
    out = []
    for module, path in _modules():
        layer = _layer(module)
        for line, name in _imports(path):
            where = f'{path.relative_to(ROOT)}:{line}: {module} imports {name}'
            if _within(name, 'rclpy') and not any(_within(module, p) for p in RCLPY_ALLOWED):
                out.append(f'{where} (rclpy outside the ROS layer)')
            top = name.split('.')[0]
            if top not in PACKAGES:
                if layer == 'csom_mapper.core' and top not in CORE_THIRD_PARTY \
                        and not _is_stdlib(top):
                    out.append(f'{where} (the core uses numpy and scipy only)')
                continue
            if _within(name, layer) and layer != 'csom_mapper':
                continue
            if not any(_within(name, allowed) for allowed in ALLOWED[layer]):
                out.append(f'{where} (layer {layer} may import {ALLOWED[layer] or "nothing"})')
    return out


def _is_stdlib(top: str) -> bool:
    return top in sys.stdlib_module_names or top == '__future__'


def test_every_import_points_down() -> None:
    """No module imports a layer above its own, and rclpy only in the ROS layer."""
    violations = _violations()
    assert not violations, '\n'.join(violations)


@pytest.mark.parametrize('module', [m for m, _ in _modules()])
def test_every_module_has_a_layer(module: str) -> None:
    """A new folder must be given its place in ALLOWED before it can hold code."""
    assert _layer(module) in ALLOWED


def test_the_check_catches_a_wrong_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A core module importing the pipeline, and a formats module importing rclpy, are caught."""
    fake = tmp_path / 'csom_mapper'
    (fake / 'core').mkdir(parents=True)
    (fake / 'formats').mkdir()
    (fake / 'core' / 'bad.py').write_text('from csom_mapper.pipeline.session import x\n')
    (fake / 'formats' / 'worse.py').write_text('def f():\n    import rclpy\n')
    monkeypatch.setattr(__import__(__name__), 'ROOT', tmp_path)
    monkeypatch.setattr(__import__(__name__), 'PACKAGES', ('csom_mapper',))
    found = _violations()
    assert any('core/bad.py:1' in v and 'may import nothing' in v for v in found), found
    assert any('formats/worse.py:2' in v and 'rclpy outside' in v for v in found), found


def _function_imports(path: Path) -> set[int]:
    """Lines of the imports inside a function body (not the module's, nor `if TYPE_CHECKING:`)."""
    lines: set[int] = set()
    for func in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines.update(node.lineno for node in ast.walk(func)
                         if isinstance(node, (ast.Import, ast.ImportFrom)))
    return lines


def _unexplained_imports() -> list[str]:
    out = []
    for _, path in _modules():
        source = path.read_text().splitlines()
        for line in sorted(_function_imports(path)):
            above = source[line - 2] if line > 1 else ''
            if '#' not in source[line - 1] and '#' not in above:
                out.append(f'{path.relative_to(ROOT)}:{line}: {source[line - 1].strip()}')
    return out


def test_every_function_level_import_says_why() -> None:
    """An import inside a function carries its reason (a comment on its line or the one above)."""
    unexplained = _unexplained_imports()
    assert not unexplained, ('imports belong at the top; one kept in a function (an optional, '
                             'heavy dependency) says why:\n' + '\n'.join(unexplained))


def test_the_check_catches_an_unexplained_import(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the function-level import without a comment is caught, not the module's."""
    fake = tmp_path / 'csom_mapper' / 'formats'
    fake.mkdir(parents=True)
    (fake / 'lazy.py').write_text(
        'import json\n'
        'from typing import TYPE_CHECKING\n'
        'if TYPE_CHECKING:\n'
        '    import os\n'
        '\n'
        'def bare():\n'
        '    import csv\n'
        '\n'
        'def beside():\n'
        '    import sys  # the reason\n'
        '\n'
        'def above():\n'
        '    # the reason\n'
        '    from math import pi\n'
        '\n'
        'class Holder:\n'
        '    def method(self):\n'
        '        def inner():\n'
        '            import zlib\n')
    monkeypatch.setattr(__import__(__name__), 'ROOT', tmp_path)
    monkeypatch.setattr(__import__(__name__), 'PACKAGES', ('csom_mapper',))
    found = _unexplained_imports()
    assert [v.split(': ', 1)[0] for v in found] == [
        'csom_mapper/formats/lazy.py:7', 'csom_mapper/formats/lazy.py:19'], found


def _import_graph() -> dict[str, dict[str, str]]:
    """module -> {imported project module: where}, for every import at any depth (the
    module's, `if TYPE_CHECKING:`, inside functions); `from pkg import name` points at
    pkg.name when that is a module, else at pkg."""
    paths = dict(_modules())
    known = set(paths) | set(_compiled_modules())
    graph: dict[str, dict[str, str]] = {module: {} for module in sorted(known)}
    for module, path in paths.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module is not None:
                names = [f'{node.module}.{alias.name}' if f'{node.module}.{alias.name}' in known
                         else node.module for alias in node.names]
            else:
                continue
            for name in names:
                while name and name not in known:  # `import a.b.c` of a name inside c
                    name = name.rpartition('.')[0]
                if name and name != module:
                    graph[module].setdefault(name, f'{path.relative_to(ROOT)}:{node.lineno}')
    return graph


def _compiled_modules() -> Iterator[str]:
    """The C extensions of the packages (by their stub or their built library): they import
    nothing of the project, but are modules of their own, not their package."""
    for package in PACKAGES:
        for path in (ROOT / package).rglob('*'):
            if path.suffix in ('.pyi', '.so', '.pyd'):
                parts = list(path.relative_to(ROOT).parts)
                parts[-1] = parts[-1].split('.')[0]
                yield '.'.join(parts)


def _cycles(graph: dict[str, dict[str, str]]) -> list[list[str]]:
    """One circle of imports (its modules in order, the first repeated last) through each
    group of modules that reach each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[list[str]] = []

    def connect(module: str) -> None:  # Tarjan's strongly connected components
        index[module] = low[module] = len(index)
        stack.append(module)
        for other in graph[module]:
            if other not in index:
                connect(other)
                low[module] = min(low[module], low[other])
            elif other in stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            group = []
            while True:
                member = stack.pop()
                group.append(member)
                if member == module:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for module in sorted(graph):
        if module not in index:
            connect(module)
    circles = []
    for group in groups:
        members = set(group)
        path = [group[0]]
        seen = {group[0]: 0}
        while True:  # walk inside the group until a module repeats: that stretch is a circle
            step = min(m for m in graph[path[-1]] if m in members)
            if step in seen:
                circles.append([*path[seen[step]:], step])
                break
            seen[step] = len(path)
            path.append(step)
    return circles


def _circle_text(circle: list[str], graph: dict[str, dict[str, str]]) -> str:
    return ' -> '.join(circle) + ' (' + ', '.join(
        graph[a][b] for a, b in itertools.pairwise(circle)) + ')'


def test_no_modules_import_each_other() -> None:
    """No circle of imports, not even one closed under `if TYPE_CHECKING:` or inside a
    function: shared types belong in the lower module (or a small one both import)."""
    graph = _import_graph()
    circles = [_circle_text(circle, graph) for circle in _cycles(graph)]
    assert not circles, 'modules that import each other:\n' + '\n'.join(circles)


def test_the_check_catches_a_circle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A circle closed only under TYPE_CHECKING, and one of three closed inside a function,
    are both found and named; a package importing its own modules is no circle."""
    fake = tmp_path / 'csom_mapper'
    (fake / 'formats').mkdir(parents=True)
    (fake / '__init__.py').write_text('from csom_mapper.formats.a import A\n')
    (fake / 'formats' / 'a.py').write_text(
        'from typing import TYPE_CHECKING\n'
        'if TYPE_CHECKING:\n'
        '    from csom_mapper.formats.b import B\n')
    (fake / 'formats' / 'b.py').write_text('from csom_mapper.formats import a\n')
    (fake / 'formats' / 'c.py').write_text('import csom_mapper.formats.d\n')
    (fake / 'formats' / 'd.py').write_text('from csom_mapper.formats.e import E\n')
    (fake / 'formats' / 'e.py').write_text('def f():\n    import csom_mapper.formats.c.x\n')
    monkeypatch.setattr(__import__(__name__), 'ROOT', tmp_path)
    monkeypatch.setattr(__import__(__name__), 'PACKAGES', ('csom_mapper',))
    graph = _import_graph()
    assert _cycles(graph) == [
        ['csom_mapper.formats.a', 'csom_mapper.formats.b', 'csom_mapper.formats.a'],
        ['csom_mapper.formats.c', 'csom_mapper.formats.d', 'csom_mapper.formats.e',
         'csom_mapper.formats.c']]
    assert _circle_text(_cycles(graph)[0], graph).endswith(
        '(csom_mapper/formats/a.py:3, csom_mapper/formats/b.py:1)')
