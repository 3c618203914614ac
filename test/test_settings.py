"""Every setting is defined once: the spec, the node's declarations, replay and config/ agree."""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.srv import DescribeParameters, ListParameters
from ros_harness import NodeProcess, TestClient

from csom_mapper.cli import replay as replay_cli
from csom_mapper.core import params as core_params
from csom_mapper.core.params import CsomParams, ParamSpec
from csom_mapper.pipeline.replay import ReplayConfig, ReplayError, load_params_file
from csom_mapper.pipeline.session import SessionOptions
from csom_mapper.pipeline.settings import (
    ROS_BUILTIN_PARAMETERS,
    SETTINGS,
    check_settings,
    parameters_yaml,
    setting,
    settings_of,
)
from csom_mapper.pipeline.simulate import SimulateOptions, simulate
from csom_mapper.ros.node_params import descriptor
from msg_defs import assembler
from msg_defs.person import PersonModel
from sim_bridge import sim_node

CONFIG = Path(__file__).resolve().parents[1] / 'config'
MAPPER_FILES = ('mapper.yaml', 'gps_route.yaml', 'epuck.yaml')
SIM_FILES = ('sim.yaml',)
MAPPER_SPECS = (*CsomParams.specs(), *SETTINGS)
MAPPER_NAMES = {s.name for s in MAPPER_SPECS} | set(ROS_BUILTIN_PARAMETERS)
SIM_NAMES = {s.name for s in sim_node.PARAMETERS} | set(ROS_BUILTIN_PARAMETERS)


def _parameters(name: str) -> dict[str, Any]:
    """The `/**` ros__parameters of a file in config/."""
    data = yaml.safe_load((CONFIG / name).read_text(encoding='utf-8'))
    assert set(data) == {'/**'}, f'{name}: sections {sorted(data)}'
    return dict(data['/**']['ros__parameters'])


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def test_every_config_file_is_checked_here() -> None:
    """A new parameter file in config/ must be added to the lists of this module."""
    assert {p.name for p in CONFIG.glob('*.yaml')} == {*MAPPER_FILES, *SIM_FILES}


def test_mapper_yaml_is_generated_from_the_spec() -> None:
    """config/mapper.yaml is what `csom params` prints (`csom params --out config/mapper.yaml`)."""
    assert (CONFIG / 'mapper.yaml').read_text(encoding='utf-8') == parameters_yaml()


@pytest.mark.parametrize('spec', MAPPER_SPECS, ids=lambda s: s.name)
def test_every_spec_entry_is_in_mapper_yaml_with_its_default_and_help(spec: ParamSpec) -> None:
    """The value is the default; the comment line above it is the help (and the range)."""
    assert _parameters('mapper.yaml')[spec.name] == _plain(spec.default)
    lines = (CONFIG / 'mapper.yaml').read_text(encoding='utf-8').splitlines()
    (at,) = [i for i, line in enumerate(lines) if line.strip().startswith(f'{spec.name}:')]
    assert lines[at - 1].strip().startswith(f'# {spec.description}')
    if spec.choices or spec.low is not None:
        assert lines[at - 1].endswith(f'({spec.allowed()})')


@pytest.mark.parametrize('name', MAPPER_FILES)
def test_mapper_files_hold_mapper_node_parameters_with_good_values(name: str) -> None:
    """Every key is declared by mapper_node (the spec is its declarations) and is valid."""
    values = _parameters(name)
    assert set(values) <= MAPPER_NAMES, sorted(set(values) - MAPPER_NAMES)
    csom = {k: v for k, v in values.items() if k in CsomParams().to_dict()}
    CsomParams().replace(**csom)
    check_settings({k: v for k, v in values.items() if k not in csom})


def test_sim_yaml_holds_sim_node_parameters() -> None:
    """config/sim.yaml sets only what sim_node declares (its PARAMETERS)."""
    values = _parameters('sim.yaml')
    assert set(values) <= SIM_NAMES, sorted(set(values) - SIM_NAMES)
    for spec in sim_node.PARAMETERS:
        if spec.name in values and spec.default is not None:
            assert type(values[spec.name]) is type(_plain(spec.default)), spec.name


@pytest.mark.parametrize('name', MAPPER_FILES)
def test_replay_takes_the_projects_files_without_a_note(name: str) -> None:
    """No file of the project's is warned about: node-only keys are accepted quietly."""
    config = load_params_file(CONFIG / name, ReplayConfig())
    assert config.notes == []


def test_an_unknown_key_is_named_and_a_node_only_key_is_not(tmp_path: Path) -> None:
    """A typo gets a warning naming it; map_file and use_sim_time do not apply offline."""
    path = tmp_path / 'p.yaml'
    path.write_text("/**:\n  ros__parameters:\n    lerning_rate: 0.2\n    map_file: 'm.json'\n"
                    '    use_sim_time: true\n    echo_every: 3\n    reorder_window: 0.0\n')
    config = load_params_file(path, ReplayConfig())
    assert len(config.notes) == 1 and "'lerning_rate' is not a mapper_node parameter" in \
        config.notes[0]
    assert "did you mean 'learning_rate'?" in config.notes[0]
    assert config.session.reorder_window == 0.0 and config.params == {}


def test_a_bad_value_in_a_params_file_names_the_setting(tmp_path: Path) -> None:
    """The spec's check, with the file's name: exit 2 in the command line."""
    path = tmp_path / 'p.yaml'
    path.write_text("/**:\n  ros__parameters:\n    pose_source: 'sonar'\n")
    with pytest.raises(ReplayError, match=r"p\.yaml: pose_source must be one of 'fused', 'gps'"):
        load_params_file(path, ReplayConfig())


@pytest.fixture(scope='module')
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5 s paper-world run from `csom simulate`."""
    out = tmp_path_factory.mktemp('run5')
    simulate(out, SimulateOptions(duration=5.0, seed=0))
    return out


@pytest.mark.parametrize('name', MAPPER_FILES)
def test_csom_replay_params_file_gives_no_parameter_warning(small_run: Path, tmp_path: Path,
                                                            name: str) -> None:
    """`csom replay RUN --params config/FILE`: nothing said about the file's parameters
    (mapper.yaml, the defaults: no warning at all)."""
    proc = subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'replay', str(small_run),
                           '--params', str(CONFIG / name), '--out', str(tmp_path),
                           '--no-figure'], capture_output=True, text=True, timeout=120,
                          env={**os.environ, 'PYTHONUNBUFFERED': '1'}, check=False)
    assert proc.returncode == 0, proc.stderr
    assert 'parameter' not in proc.stderr, proc.stderr
    if name == 'mapper.yaml':
        assert 'warning' not in proc.stderr, proc.stderr


@pytest.mark.ros
def test_mapper_node_starts_with_mapper_yaml_declaring_the_spec(tmp_path: Path) -> None:
    """The real node takes config/mapper.yaml without a warning; it declares exactly the spec,
    read-only where the spec says."""
    proc = NodeProcess('mapper_node', ['--ros-args', '--params-file', str(CONFIG / 'mapper.yaml'),
                                       '-r', '__ns:=/settings'], tmp_path / 'mapper.log')
    client = TestClient()
    try:
        listed = client.call(ListParameters, '/settings/mapper_node/list_parameters',
                             ListParameters.Request()).result.names
        assert set(listed) == MAPPER_NAMES
        names = [s.name for s in MAPPER_SPECS]
        described = client.call(DescribeParameters, '/settings/mapper_node/describe_parameters',
                                DescribeParameters.Request(names=names)).descriptors
        assert {d.name: d.read_only for d in described} == {s.name: s.read_only
                                                            for s in MAPPER_SPECS}
    finally:
        client.close()
        code = proc.stop()
    output = proc.output()
    assert code == 0, output
    assert 'mapping from fused' in output
    assert 'WARN' not in output and 'warning' not in output.lower(), output


@pytest.mark.parametrize('spec', [*MAPPER_SPECS, *sim_node.PARAMETERS], ids=lambda s: s.name)
def test_descriptors_carry_the_spec(spec: ParamSpec) -> None:
    """Type, help, read-only flag, and the range when both ends are bounded."""
    d = descriptor(spec)
    assert (d.name, d.description, d.read_only) == (spec.name, spec.description, spec.read_only)
    bounded = spec.low is not None and spec.high is not None
    ranges = d.floating_point_range if spec.type is float else d.integer_range
    if spec.type in (int, float):
        assert len(ranges) == (1 if bounded else 0)
    if bounded and spec.type in (int, float):
        assert (ranges[0].from_value, ranges[0].to_value) == (spec.low, spec.high)


def test_session_settings_are_read_only_and_csom_live_but_the_victim_mode() -> None:
    """Settings are fixed for a run; of the CSOM only victim_position_mode is."""
    assert all(s.read_only for s in SETTINGS)
    assert [s.name for s in CsomParams.specs() if s.read_only] == ['victim_position_mode']


def test_session_options_and_replay_config_defaults_are_the_specs() -> None:
    """SessionOptions() is the defaults, each option that is a setting's value its default;
    ReplayConfig holds them, and the IR topics."""
    assert SessionOptions() == SessionOptions.from_settings({})
    options = {f.name for f in dataclasses.fields(SessionOptions)}
    for spec in settings_of('session'):
        if spec.name in options and spec.name != 'datum':
            assert getattr(SessionOptions(), spec.name) == spec.default, spec.name
    config = ReplayConfig()
    assert config.session == SessionOptions() and not config.free_space_given
    assert config.ir_topics == setting('ir_topics').default


def test_session_options_take_settings_by_name() -> None:
    """with_settings converts the settings that are not options as they are (IR topics,
    datum, person) and keeps what is not given; a bad option is refused by its spec."""
    options = SessionOptions().with_settings({'ir_topics': ['a/x', 'b/y'], 'datum': [0.0],
                                              'person_gate': False, 'reorder_window': 1})
    assert (options.ir_keys, options.datum, options.person, options.reorder_window) == (
        ('x', 'y'), None, None, 1.0)
    again = options.with_settings({'person_gate': True, 'person_max_span': 2.0})
    assert again.person == PersonModel(max_span=2.0) and again.ir_keys == ('x', 'y')
    with pytest.raises(ValueError, match='reorder_window must be >= 0'):
        SessionOptions(reorder_window=-1.0)


def test_replay_options_over_a_file_keep_its_other_person_settings(tmp_path: Path) -> None:
    """--person-gate over a file that turned the gate off and set a span: the file's span."""
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    person_gate: false\n'
                    '    person_max_span: 2.0\n    free_space_from: pose\n')
    parser = argparse.ArgumentParser()
    replay_cli.add_arguments(parser)
    config = replay_cli.config_from_args(parser.parse_args(['bag', '--params', str(path),
                                                            '--person-gate']))
    assert config.session.person == PersonModel(max_span=2.0)
    assert config.free_space_given and config.session.free_space_from == 'pose'
    assert config.sources['person_gate'] == 'option'
    assert config.sources['person_max_span'] == 'params file'


def test_csom_replay_has_an_option_per_session_setting() -> None:
    """Each session setting is an option, with the spec's help and default."""
    parser = argparse.ArgumentParser()
    replay_cli.add_arguments(parser)
    actions = {a.dest: a for a in parser._actions}
    for spec in settings_of('session'):
        action = actions[spec.name]
        assert spec.description in (action.help or ''), spec.name
        assert action.default is None  # not given: the parameter file's value or the default
        if spec.choices:
            assert tuple(action.choices or ()) == spec.choices
    assert '(default: 5.0)' in (actions['reorder_window'].help or '')
    args = parser.parse_args(['bag', '--out', 'o', '--reorder-window', '0.5', '--datum', '47',
                              '8', '400', '--no-clamp-ranges', '--ir-topics', 'a/x', 'b/y'])
    config = replay_cli.config_from_args(args)
    options = config.session
    assert (options.reorder_window, options.datum, options.clamp_ranges, config.ir_topics,
            options.ir_keys) == (0.5, (47.0, 8.0, 400.0), False, ('a/x', 'b/y'), ('x', 'y'))
    assert config.ir_topics_given and config.sources['datum'] == 'option'


def test_the_choice_lists_are_defined_once() -> None:
    """msg_defs' assembler and the settings use the core's tuples."""
    assert assembler.POSE_SOURCES is core_params.POSE_SOURCES
    assert assembler.FREE_SPACE_SOURCES is core_params.FREE_SPACE_SOURCES
    assert assembler.VICTIM_MODES is core_params.VICTIM_POSITION_MODES
    by_name = {s.name: s for s in MAPPER_SPECS}
    assert by_name['pose_source'].choices is core_params.POSE_SOURCES
    assert by_name['free_space_from'].choices is core_params.FREE_SPACE_SOURCES
    assert by_name['victim_position_mode'].choices is core_params.VICTIM_POSITION_MODES


@pytest.mark.parametrize(('values', 'message'), [
    ({'reorder_window': -1.0}, 'reorder_window must be >= 0, got -1.0'),
    ({'marker_rate': 0}, 'marker_rate must be > 0, got 0'),
    ({'clamp_ranges': 1}, 'clamp_ranges must be true or false'),
    ({'ir_topics': 'ir/front_0'}, 'ir_topics must be a list of strings'),
    ({'datum': [47.0, 8.0]}, r'datum must be \[lat, lon, alt\] or \[0.0\]'),
    ({'datum': [95.0, 8.0, 0.0]}, r'datum must be \[lat, lon, alt\]'),
    ({'echo_every': 1.5}, 'echo_every must be >= 0, got 1.5'),
    ({'executor': 'multi'}, "unknown setting 'executor'"),
])
def test_a_bad_setting_is_refused_with_what_it_may_be(values: dict[str, Any],
                                                      message: str) -> None:
    """check_settings raises ValueError naming the setting and its range."""
    with pytest.raises(ValueError, match=message):
        check_settings(values)


def test_values_are_converted_to_the_spec_type() -> None:
    """An integer for a float, a list to a tuple: what the node and replay then use."""
    assert check_settings({'reorder_window': 1, 'datum': [47, 8, 400], 'echo_every': 2.0}) == {
        'reorder_window': 1.0, 'datum': (47.0, 8.0, 400.0), 'echo_every': 2}
