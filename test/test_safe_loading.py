"""Files are data: no unsafe loader anywhere in the source, and loading a map, route graph,
world, parameter file or bag runs no code and writes nothing.

The source scan reads the AST of every Python file of the repository (like test_layers.py),
so an unsafe call fails here even where no test runs it. The loading checks watch the
interpreter's audit events (PEP 578) while the real loaders read real files.
"""

from __future__ import annotations

import ast
import importlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from csom_mapper import ConstructiveSOM
from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import open_bag
from csom_mapper.bags.writer import BagWriter
from csom_mapper.cli import synthetic
from csom_mapper.formats.mapfile import load_som, save_som
from csom_mapper.formats.route_graph import export_route_graph, som_from_route_graph
from csom_mapper.pipeline.replay import ReplayConfig, ReplayError, load_params_file
from csom_mapper.ros.bag_record import message_class
from sim_bridge.errors import WorldError
from sim_bridge.world import load_world, save_world

ROOT = Path(__file__).resolve().parents[1]
#: Folders that hold no source of this project (ruff.toml's exclusions, caches, git).
NOT_SOURCE = {'.venv', 'build', 'install', 'log', 'runs', '.git', '.mypy_cache',
              '.ruff_cache', '.pytest_cache', '.hypothesis'}
#: Modules that turn bytes into objects by running code: never imported.
PICKLERS = {'pickle', '_pickle', 'cPickle', 'cloudpickle', 'dill', 'jsonpickle', 'joblib',
            'marshal', 'shelve'}
#: PyYAML's loaders that construct Python objects from tags (yaml.load without SafeLoader).
UNSAFE_YAML = {'load', 'load_all', 'full_load', 'full_load_all', 'unsafe_load',
               'unsafe_load_all', 'Loader', 'FullLoader', 'UnsafeLoader', 'CLoader',
               'CFullLoader', 'CUnsafeLoader'}
#: Builtins that run a string as code.
CODE_BUILTINS = {'eval', 'exec', 'compile'}
#: (file, what) allowed on purpose, with the reason: no file a user gives is read there.
ALLOWED = {
    # runs this repository's own README examples, so the documentation cannot rot
    ('test/test_readme.py', 'calls exec()'),
    ('test/test_readme.py', 'calls compile()'),
}


def _sources(root: Path) -> Iterator[Path]:
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in NOT_SOURCE)
        yield from (Path(folder) / f for f in sorted(files) if f.endswith('.py'))


def _unsafe(path: Path) -> Iterator[tuple[int, str]]:
    """(line, what) of every unsafe loader, pickle or code-running call in one file."""
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    yaml_names = {'yaml'}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split('.')[0] in PICKLERS:
                    yield node.lineno, f'imports {alias.name}'
                if alias.name == 'yaml':
                    yaml_names.add(alias.asname or 'yaml')
        elif isinstance(node, ast.ImportFrom):
            top = (node.module or '').split('.')[0]
            if top in PICKLERS:
                yield node.lineno, f'imports from {node.module}'
            if node.module == 'yaml':
                for alias in node.names:
                    if alias.name in UNSAFE_YAML:
                        yield node.lineno, f'imports yaml.{alias.name}'
        elif isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id in yaml_names \
                    and node.attr in UNSAFE_YAML:
                yield node.lineno, f'uses yaml.{node.attr} (use yaml.safe_load)'
            if node.attr in ('read_pickle', 'system', 'popen') and isinstance(node.value,
                                                                              ast.Name):
                yield node.lineno, f'calls {node.value.id}.{node.attr}'
        elif isinstance(node, ast.Call):
            yield from _unsafe_call(node)


def _unsafe_call(node: ast.Call) -> Iterator[tuple[int, str]]:
    func = node.func
    name = func.id if isinstance(func, ast.Name) else \
        func.attr if isinstance(func, ast.Attribute) else ''
    if isinstance(func, ast.Name) and name in CODE_BUILTINS:
        yield node.lineno, f'calls {name}()'
    keywords = {k.arg: k.value for k in node.keywords}
    for flag in ('allow_pickle', 'shell'):
        value = keywords.get(flag)
        if value is not None and not (isinstance(value, ast.Constant) and value.value is False):
            yield node.lineno, f'passes {flag}={ast.unparse(value)}'
    if name == 'YAML':  # ruamel.yaml: only the safe loader
        typ = keywords.get('typ')
        if not (isinstance(typ, ast.Constant) and typ.value == 'safe'):
            yield node.lineno, "makes a ruamel YAML() without typ='safe'"


def _violations(root: Path) -> list[str]:
    return [f'{path.relative_to(root)}:{line}: {what}'
            for path in _sources(root) for line, what in _unsafe(path)
            if (path.relative_to(root).as_posix(), what) not in ALLOWED]


def test_no_unsafe_loader_pickle_or_eval_in_the_source() -> None:
    """No pickle, no yaml.load/unsafe loaders, no eval/exec/compile, no shell=True."""
    found = _violations(ROOT)
    assert not found, 'files are data; load them with safe loaders:\n' + '\n'.join(found)


def test_the_scan_catches_each_unsafe_pattern(tmp_path: Path) -> None:
    """Each pattern in a file of its own is caught, with its line; the safe forms are not."""
    bad = {
        'a.py': 'import pickle\n',
        'b.py': 'from shelve import open\n',
        'c.py': 'import yaml as y\ny.load(text, Loader=y.Loader)\n',
        'd.py': 'from yaml import unsafe_load\n',
        'e.py': 'x = 1\neval("1")\n',
        'f.py': 'import numpy\nnumpy.load("f.npy", allow_pickle=True)\n',
        'g.py': 'import subprocess\nsubprocess.run("ls", shell=True)\n',
        'h.py': "from ruamel.yaml import YAML\nYAML(typ='unsafe')\n",
        'i.py': 'import os\nos.system("true")\n',
    }
    (tmp_path / 'pkg').mkdir()
    for name, text in bad.items():
        (tmp_path / 'pkg' / name).write_text(text)
    (tmp_path / 'pkg' / 'ok.py').write_text(
        "import yaml\nfrom ruamel.yaml import YAML\nyaml.safe_load('a: 1')\nYAML(typ='safe')\n"
        "import subprocess\nsubprocess.run(['ls'], shell=False)\nmodel.eval\n")
    (tmp_path / '.venv').mkdir()
    (tmp_path / '.venv' / 'skip.py').write_text('import pickle\n')
    found = _violations(tmp_path)
    assert sorted(v.split(': ')[0] for v in found) == [
        'pkg/a.py:1', 'pkg/b.py:1', 'pkg/c.py:2', 'pkg/c.py:2', 'pkg/d.py:1', 'pkg/e.py:2',
        'pkg/f.py:2', 'pkg/g.py:2', 'pkg/h.py:2', 'pkg/i.py:2'], found


# -- loading runs no code and writes nothing -------------------------------------------------

#: Audit events of running code, starting processes, or changing files and folders.
_ACTIONS = {'exec', 'compile', 'import', 'os.system', 'subprocess.Popen', 'os.exec',
            'os.posix_spawn', 'os.spawn', 'os.fork', 'os.remove', 'os.rename', 'os.mkdir',
            'os.rmdir', 'os.symlink', 'os.link', 'os.truncate', 'os.chmod', 'os.chown',
            'os.utime', 'shutil.rmtree', 'shutil.copyfile', 'shutil.move'}
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
_seen: list[tuple[str, tuple[Any, ...]]] | None = None


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if _seen is None:
        return
    if event in _ACTIONS:
        _seen.append((event, args))
    elif event == 'open':
        mode, flags = args[1], args[2]
        if (isinstance(mode, str) and set(mode) & set('wax+')) or \
                (isinstance(flags, int) and flags & _WRITE_FLAGS):
            _seen.append((event, args))


def _watched(load: Callable[[], Any]) -> list[tuple[str, tuple[Any, ...]]]:
    """The code-running and file-changing events of one call of `load`."""
    global _seen
    if _audit not in _hooked:
        sys.addaudithook(_audit)  # permanent; a no-op while _seen is None
        _hooked.append(_audit)
    load()  # once before watching: lazy imports and caches of the first call are not data's
    _seen = []
    try:
        load()
        return _seen
    finally:
        _seen = None


_hooked: list[Callable[[str, tuple[Any, ...]], None]] = []


@pytest.fixture(scope='module')
def data_files(tmp_path_factory: pytest.TempPathFactory, shared_data: Path) -> dict[str, Path]:
    """A map file, its route graph, a world file, a parameter file and a bag, each real."""
    folder = tmp_path_factory.mktemp('data')
    som = ConstructiveSOM()
    for obs in synthetic.synthetic_run(seed=1)[:300]:
        som.observe(obs)
    files = {'map': save_som(som, folder / 'map.json'),
             'graph': export_route_graph(som, folder / 'map.geojson'),
             'world': save_world(load_world('paper'), folder / 'world.yaml'),
             'nav2': shared_data / 'nav2_route' / 'aws_graph.geojson',
             'params': ROOT / 'config' / 'gps_route.yaml'}
    with BagWriter(folder / 'bag') as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        store = bag.typestore
        msg = store.types['std_msgs/msg/String'](data='hello')
        bag.write('/chatter', 1, store.serialize_cdr(msg, 'std_msgs/msg/String'))
    files['bag'] = folder / 'bag'
    return files


def _read_bag(path: Path) -> None:
    with open_bag(path) as bag:
        for message in bag.messages():
            bag.deserialize(message)


LOADERS: dict[str, Callable[[Path], Any]] = {
    'map': load_som,
    'graph': som_from_route_graph,
    'nav2': som_from_route_graph,
    'world': load_world,  # validated: the ground truth is built
    'params': lambda p: load_params_file(p, ReplayConfig()),
    'bag': _read_bag,
}


@pytest.mark.parametrize('kind', sorted(LOADERS))
def test_loading_a_file_runs_no_code_and_writes_nothing(data_files: dict[str, Path],
                                                         kind: str) -> None:
    """No exec, compile, import, process, and no file opened for writing or changed."""
    assert _watched(lambda: LOADERS[kind](data_files[kind])) == []


def test_the_watch_sees_imports_and_writes(tmp_path: Path) -> None:
    """The watch itself: a write, a removal and a module's code run (a first import) are
    each seen."""
    target = tmp_path / 'x.txt'

    def act() -> None:
        target.write_text('x')
        target.unlink()
        fresh = next(m for m in ('colorsys', 'netrc', 'tabnanny', 'quopri', 'pyclbr')
                     if m not in sys.modules)
        importlib.import_module(fresh)  # its code runs: an 'exec' event

    events = {event for event, _ in _watched(act)}
    assert {'open', 'os.remove', 'exec'} <= events


PAYLOAD = "!!python/object/apply:builtins.open ['{marker}', 'w']"


def test_python_tags_in_yaml_files_are_refused_not_run(tmp_path: Path) -> None:
    """A tag that would create a file if PyYAML or ruamel constructed it: refused by the
    world loader, the parameter-file reader and the bag reader; no file appears."""
    marker = tmp_path / 'ran'
    tag = PAYLOAD.format(marker=marker)
    world = tmp_path / 'world.yaml'
    world.write_text(f'format: csom_world\nversion: 1\nname: {tag}\n')
    with pytest.raises(WorldError, match='not valid YAML'):
        load_world(world)
    params = tmp_path / 'params.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    learning_rate: {tag}\n')
    with pytest.raises(ReplayError, match='not valid YAML'):
        load_params_file(params, ReplayConfig())
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text(f'rosbag2_bagfile_information: {tag}\n')
    (bag / 'bag_0.mcap').write_bytes(b'')
    with pytest.raises(BagError):
        open_bag(bag)
    assert not marker.exists()


def test_a_type_name_from_a_bag_or_the_graph_imports_nothing() -> None:
    """'this/msg/Zen' (a bag's or a publisher's type name) used to import the module `this`;
    a name that is no installed interface package is a BagError before any import."""
    assert 'this' not in sys.modules
    with pytest.raises(BagError, match='no interface package this'):
        message_class('this/msg/Zen')
    assert 'this' not in sys.modules
    with pytest.raises(BagError, match='not a ROS 2 message type name'):
        message_class('os.path/msg/X')
    assert message_class('std_msgs/msg/String').__name__ == 'String'

