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


def test_every_path_in_the_architecture_doc_exists() -> None:
    """Each `dir/file.py|.md|.yaml` (or `dir/`) in backticks in docs/architecture.md is there."""
    text = (REPO / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    quoted = re.findall(r'`([^`\s]+)`', text)
    paths = [q for q in quoted if '/' in q and q.endswith(('.py', '.md', '.yaml', '/'))]
    assert len(paths) >= 20, f'too few paths found, is the pattern right? {paths}'
    missing = [p for p in paths if not (REPO / p).exists()]
    assert not missing, f'docs/architecture.md names paths that do not exist: {missing}'
