"""The package installs as ROS expects: what `ros2 run` and the ament index need is there."""

from __future__ import annotations

import ast
import configparser
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'csom_mapper'
#: Folders that hold no source of the project (tools' output and caches).
NOT_SOURCE = {'build', 'install', 'log', 'runs', '__pycache__'}
#: A document outside the repository; written in two pieces so this file does not cite it.
OUTSIDE_DOC = 'DES' + 'IGN'


def console_scripts() -> list[str]:
    """Executable names declared in setup.py's console_scripts, read without running setup.py."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    entries = ast.literal_eval(value)
                    return [entry.split('=')[0].strip() for entry in entries]
    raise AssertionError('setup.py declares no console_scripts')


def test_package_xml_is_format_3_ament_python_with_its_dependencies() -> None:
    """package.xml: format 3, the right name, build type and the runtime dependencies."""
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('export/build_type') == 'ament_python'
    exec_deps = {e.text for e in root.findall('exec_depend')}
    for dep in ('rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'nav_msgs', 'geometry_msgs',
                'visualization_msgs', 'rosgraph_msgs', 'python3-numpy', 'python3-scipy'):
        assert dep in exec_deps, f'package.xml lacks exec_depend {dep}'
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}


def test_setup_cfg_puts_scripts_where_ros2_run_looks() -> None:
    """setup.cfg sends console scripts to lib/<package>, the folder `ros2 run` searches."""
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(REPO / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{PACKAGE}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{PACKAGE}'
    assert (REPO / 'resource' / PACKAGE).is_file()


@pytest.mark.slow
def test_colcon_build_installs_every_executable_and_the_ament_marker(tmp_path: Path) -> None:
    """colcon build into a temporary folder; every console script lands in lib/csom_mapper,
    the view's page in the installed package."""
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.fail(f'colcon is not installed next to {sys.executable} (test extra)')
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    result = subprocess.run(
        [str(colcon), '--log-base', str(tmp_path / 'log'), 'build',
         '--base-paths', str(REPO), '--packages-select', PACKAGE,
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install')],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, check=False,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    prefix = tmp_path / 'install' / PACKAGE
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), 'ament index marker missing'
    assert (prefix / 'share' / PACKAGE / 'package.xml').is_file()
    scripts = console_scripts()
    assert 'csom' in scripts
    # csom view serves its page from the install (package data), never from the network
    for asset in ('index.html', 'view.js', 'view.css'):
        found = list(prefix.rglob(f'csom_mapper/view/static/{asset}'))
        assert found, f'the view asset {asset} is not installed'
    for name in scripts:
        exe = prefix / 'lib' / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing or not executable'


def test_colcon_finds_both_packages_the_interfaces_first(tmp_path: Path) -> None:
    """colcon stops crawling at the repository's own package.xml; naming both folders as base
    paths (docs/interfaces.md) finds csom_msgs and csom_mapper, csom_msgs first because
    csom_mapper depends on it."""
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.fail(f'colcon is not installed next to {sys.executable} (test extra)')
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    alone = subprocess.run([str(colcon), 'list', '--names-only', '--base-paths', str(REPO)],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
                           check=False)
    assert alone.stdout.split() == [PACKAGE], alone.stderr
    both = subprocess.run(
        [str(colcon), 'list', '--topological-order', '--base-paths', str(REPO),
         str(REPO / 'msg_defs' / 'csom_msgs')],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False)
    assert both.returncode == 0, both.stderr
    rows = [line.split() for line in both.stdout.splitlines()]
    assert [(r[0], r[2]) for r in rows] == [('csom_msgs', '(ros.ament_cmake)'),
                                             (PACKAGE, '(ros.ament_python)')], both.stdout

def repository_files(*suffixes: str) -> list[Path]:
    """The repository's files with these suffixes, without hidden folders or build output."""
    out = []
    for path in sorted(REPO.rglob('*')):
        parts = path.relative_to(REPO).parts
        if any(p.startswith('.') or p in NOT_SOURCE or p.endswith('.egg-info') for p in parts):
            continue
        if path.suffix in suffixes and path.is_file():
            out.append(path)
    return out


def test_no_file_cites_a_document_outside_the_repository() -> None:
    """Comments and docs cite files of the repository, never the design notes kept elsewhere."""
    needles = (f'{OUTSIDE_DOC}.md', f'{OUTSIDE_DOC} §')
    files = repository_files('.py', '.md', '.yaml')
    assert REPO / 'docs' / 'architecture.md' in files
    found = [f'{path.relative_to(REPO)}:{n}: {line.strip()}'
             for path in files
             for n, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1)
             if any(needle in line for needle in needles)]
    assert not found, '\n'.join(found)


#: The documentation: the README, the changelog, every page under docs/, the bench folder's note.
PAGES = [REPO / 'README.md', REPO / 'CHANGELOG.md', *sorted((REPO / 'docs').glob('*.md')),
         REPO / 'bench' / 'README.md']
#: The endings of a repository path quoted in a page.
PATH_ENDINGS = ('.py', '.pyi', '.c', '.md', '.yaml', '.txt', '.png', '.html', '.js', '.css', '/')
#: Links out of the repository.
EXTERNAL = ('http://', 'https://', 'mailto:')
_FENCE = re.compile(r'^```.*?^```', re.MULTILINE | re.DOTALL)
_LINK = re.compile(r'\]\(([^)\s]+)\)')
#: What a page must not say: a reason stands on its own, not on a ticket or on the past.
_STALE = re.compile(r'issue [0-9]+|of before', re.IGNORECASE)


def page_id(page: Path) -> str:
    """A page's path from the repository root, as a test id."""
    return str(page.relative_to(REPO))


def prose(page: Path) -> str:
    """A page's text without its fenced code blocks (shell comments are no headings)."""
    return _FENCE.sub('', page.read_text(encoding='utf-8'))


def quoted_paths(text: str) -> list[str]:
    """The repository paths a text quotes in backticks: `dir/file.py`, `dir/`.

    A path into a user's own folders is not the repository's: under `runs/` or `../`, or under
    a placeholder in capitals (`DIR/results.md`, `OUT/map.json`)."""
    out = []
    for q in re.findall(r'`([^`\s]+)`', text):
        if '/' not in q or not q.endswith(PATH_ENDINGS) or q.startswith(('/', *EXTERNAL)):
            continue
        first = q.split('/')[0]
        if first in ('runs', '..') or re.fullmatch(r'[A-Z_]+', first):
            continue
        out.append(q)
    return out


def in_repo(path: str) -> bool:
    """The path exists in the repository; a pattern (`test/test_fuzz_*.py`) matches a file."""
    return any(REPO.glob(path)) if '*' in path else (REPO / path).exists()


def anchors(page: Path) -> set[str]:
    """The anchors of a page's headings, as GitHub makes them (lower case, punctuation
    dropped, spaces as hyphens, a repeated heading numbered -1, -2, ...)."""
    seen: dict[str, int] = {}
    for heading in re.findall(r'^#{1,6} +(.+?) *$', prose(page), re.MULTILINE):
        slug = re.sub(r'[^\w\- ]', '', heading.lower()).replace(' ', '-')
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        if n:
            slug = f'{slug}-{n}'
        seen.setdefault(slug, 1)
    return set(seen)


def links(page: Path) -> list[str]:
    """The link targets of a page's prose that stay in the repository."""
    return [t for t in _LINK.findall(prose(page)) if not t.startswith(EXTERNAL)]


def test_the_path_pattern_finds_what_the_pages_name() -> None:
    """The pattern itself: repository paths kept, user folders and topics left out."""
    text = ('`csom_mapper/core/som.py` `docs/` `runs/demo/` `DIR/results.md` `../shared/x.md` '
            '`gps/fix` `map.json` `/csom/victims/`')
    assert quoted_paths(text) == ['csom_mapper/core/som.py', 'docs/']
    paths = [p for page in PAGES for p in quoted_paths(page.read_text(encoding='utf-8'))]
    assert len(paths) >= 100, f'too few paths found, is the pattern right? {paths}'
    architecture = quoted_paths((REPO / 'docs' / 'architecture.md').read_text(encoding='utf-8'))
    assert len(architecture) >= 20, architecture


@pytest.mark.parametrize('page', PAGES, ids=page_id)
def test_every_path_a_page_names_exists(page: Path) -> None:
    """Each `dir/file.py|.md|.yaml|...` (or `dir/`) a page quotes in backticks is there, so a
    rename that forgets a page fails the tests."""
    missing = [p for p in quoted_paths(page.read_text(encoding='utf-8')) if not in_repo(p)]
    assert not missing, f'{page_id(page)} names paths that do not exist: {missing}'


@pytest.mark.parametrize('page', PAGES, ids=page_id)
def test_every_link_of_a_page_leads_somewhere(page: Path) -> None:
    """Each relative link of a page names a file that exists and, with #anchor, a heading of
    that file (the pages link each other's sections)."""
    broken = []
    for target in links(page):
        path, _, anchor = target.partition('#')
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f'{target}: no such file')
        elif anchor and dest.suffix == '.md' and anchor not in anchors(dest):
            broken.append(f'{target}: no heading #{anchor} in {dest.relative_to(REPO)}')
    assert not broken, f'{page_id(page)}: ' + '; '.join(broken)


def test_the_readme_links_every_docs_page() -> None:
    """The README is the front page: every page under docs/ is linked from it."""
    readme = REPO / 'README.md'
    linked = {(REPO / t.partition('#')[0]).resolve() for t in links(readme)}
    pages = sorted((REPO / 'docs').glob('*.md'))
    assert pages, 'docs/ has no page'
    unlinked = [page_id(p) for p in pages if p.resolve() not in linked]
    assert not unlinked, f'README.md links no {unlinked}'


@pytest.mark.parametrize('page', PAGES, ids=page_id)
def test_no_page_leans_on_a_ticket_or_on_the_past(page: Path) -> None:
    """No issue numbers and no "of before": each reason in the docs stands on its own."""
    found = [f'{n}: {line.strip()}'
             for n, line in enumerate(page.read_text(encoding='utf-8').splitlines(), 1)
             if _STALE.search(line)]
    assert not found, f'{page_id(page)}:\n' + '\n'.join(found)
