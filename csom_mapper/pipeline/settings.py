"""Every setting of the mapper besides the CSOM's own: name, type, default, range or choices,
help, and who reads it.

The CSOM's parameters are `CsomParams` (csom_mapper.core.params); the settings here are the
rest of mapper_node's parameters, as `ParamSpec`s (csom_mapper.core.param_spec) with a scope.
The options of the message layer's assembler (pose_source, free_space_from, the fallback
sigmas, ir_offset, ...) are declared once, by `AssemblerOptions` (msg_defs.assembler), and
listed here among the others. The scopes:

- 'session': how messages become observations (`SessionOptions`); the live node and
  `csom replay` both read them, from ROS parameters or a parameter file and options.
- 'node': the live node alone (QoS, markers, the map file, timers); a parameter file read
  offline may hold them, and replay accepts them without a word: they do not apply there.

All of them are read-only: they are fixed for a run. From this one list come mapper_node's
parameter declarations and descriptors, `csom replay`'s options and `--params` handling,
`SessionOptions`' defaults and config/mapper.yaml (`parameters_yaml`, printed by
`csom params`; test/test_settings.py checks the file is that text).
"""

from __future__ import annotations

import difflib
import math
import textwrap
from collections.abc import Iterable, Mapping
from typing import Any, Final

from csom_mapper.core.param_spec import ParamSpec, field_specs, param_spec
from csom_mapper.core.params import CsomParams
from csom_mapper.core.wall_heading import WALL_HEADING_MODES
from csom_mapper.pipeline.pose_filter import PoseFilterParams
from csom_mapper.pipeline.twist_odometry import ODOMETRY_FIELDS
from msg_defs import contract
from msg_defs.assembler import AssemblerOptions
from msg_defs.person import DEFAULT_PERSON, PersonModel

__all__ = [
    'INPUT_QOS',
    'PERSON_SETTINGS',
    'ROS_BUILTIN_PARAMETERS',
    'SETTINGS',
    'check_settings',
    'datum_from',
    'nearest_name',
    'parameters_help',
    'parameters_yaml',
    'person_model',
    'person_settings',
    'setting',
    'settings_of',
]

INPUT_QOS: Final = ('auto', 'reliable', 'best_effort')
TIME_JUMP_ACTIONS: Final = ('keep', 'reset')
# Declared by rclpy on every node: a parameter file may set them; they mean nothing offline.
ROS_BUILTIN_PARAMETERS: Final = ('use_sim_time', 'start_type_description_service')


_FILTER: Final = PoseFilterParams()  # the pose filter's defaults, for its settings
_ASSEMBLER: Final = {spec.name: spec for spec in field_specs(AssemblerOptions)}


def _assembler(name: str) -> ParamSpec:
    """The assembler option `name` as a read-only session setting (its spec is the option's)."""
    return _ASSEMBLER[name]._replace(read_only=True, scope='session')


def _setting(name: str, default: Any, text: str, *, scope: str, **facts: Any) -> ParamSpec:
    """A read-only setting declared here."""
    return param_spec(name, default, text, read_only=True, scope=scope, **facts)


SETTINGS: Final[tuple[ParamSpec, ...]] = (
    _assembler('pose_source'),
    _assembler('gps_fallback_sigma'),
    _assembler('yaw_fallback_sigma'),
    _assembler('imu_mode'),
    _assembler('imu_relative'),
    _setting('gyro_arw', _FILTER.gyro_arw, "for 'fused' with imu_mode 'differential' or "
             "'rate': the gyro's angle random walk (rad/sqrt(s)); a turn adds its square per "
             "second to the heading's variance", scope='session', low=0.0, high=1.0),
    _setting('gyro_scale_error', _FILTER.gyro_scale_error, "the gyro's scale error (a "
             'fraction, 1 sigma); a turn adds its square per radian turned', scope='session',
             low=0.0, high=1.0),
    _setting('gyro_bias_sigma', _FILTER.gyro_bias_sigma, "the gyro bias's prior standard "
             'deviation (rad/s), estimated as a filter state', scope='session', low=0.0,
             high=1.0),
    _setting('gyro_bias_walk', _FILTER.gyro_bias_walk, 'how fast that bias wanders (rad/s '
             'per sqrt(s))', scope='session', low=0.0, high=1.0),
    _setting('gps_only_speed_noise', _FILTER.gps_only_speed_noise, "for 'fused' without "
             'odometry, with the IMU turning the heading: the speed along the heading is a '
             'filter state that wanders by this (m/s per sqrt(s)), so the fixes move a robot '
             'that drives forwards; 0 = the position is a random walk', scope='session',
             low=0.0, high=100.0),
    _setting('gps_bias_share', _FILTER.gps_bias_share, "for 'fused' with odometry: the share "
             "of a fix's reported variance that is a slowly wandering bias (multipath, "
             'atmosphere), estimated as two more filter states; the rest is white noise '
             '(0 = white only, as robot_localization)', scope='session', low=0.0, high=0.99),
    _setting('gps_bias_tau', _FILTER.gps_bias_tau, 'time constant (s) of that bias '
             '(Gauss-Markov)', scope='session', low=0.0, low_open=True),
    _setting('gps_share_window', _FILTER.gps_share_window, "for 'fused' with odometry: "
             "estimate the bias's share from the last this many pairs of consecutive fixes "
             '(their difference less the odometry between them is white noise); 0 = '
             'gps_bias_share throughout', scope='session', low=0, high=100_000),
    _setting('wall_heading', 'auto', "for 'fused': the IR's hits along straight walls as a "
             "heading reference (walls run along the building's axes, 90 degrees apart: "
             "csom_mapper/core/wall_heading.py): 'off', 'auto' (the axes learnt from the first "
             "walls), 'auto_state' (learnt, then estimated by the fused pose as a state) or "
             "'axis' (the axes at wall_axis)", scope='session',
             choices=WALL_HEADING_MODES),
    _setting('wall_position', False, "for 'fused' with wall_heading: a wall seen again "
             'measures the position along its normal against where it was kept (loop '
             'closures in one dimension: csom_mapper/core/wall_map.py)', scope='session'),
    _setting('wall_axis', 0.0, "for wall_heading 'axis': the building's axes (deg from "
             'east, counter-clockwise; they repeat every 90)', scope='session', low=-360.0,
             high=360.0),
    _setting('odometry_fields', 'auto', "for 'fused': which fields of the Odometry are "
             "used, as robot_localization's odom0_config: 'pose' (x, y, yaw, by their "
             "increments), 'twist' (vx, vy, vyaw integrated in child_frame_id, base_link when "
             "empty), 'twist_yaw' (vx, vy along the pose's yaw) or 'auto' (the pose, unless "
             'its position never moves while the twist drives; see '
             'csom_mapper/pipeline/twist_odometry.py)', scope='session',
             choices=ODOMETRY_FIELDS),
    _setting('odometry_speed_scale', 1.0, "for 'fused', where the Odometry's twist is used: "
             "its linear velocity times this (a driver's speed calibration, as "
             "diff_drive_controller's wheel_radius_multiplier; measure it as the fixes' "
             "distance over the twist's, docs/own-robot.md)", scope='session', low=0.0,
             high=10.0, low_open=True),
    _setting('odometry_speed_scale_auto', True, "for 'fused', where the Odometry's twist is "
             "used: estimate the speed scale from the fixes (the median over 10 s windows of "
             "the fixes' chord over the twist's, where the fixes moved 5 m or more), starting "
             'from odometry_speed_scale; see csom_mapper/pipeline/twist_odometry.py',
             scope='session'),
    _setting('on_time_jump', 'keep', "when an input's header time goes back by more than 1 s "
             '(a restarted sim, bag_play --loop): the held messages are applied, the reorder '
             "window and the pose estimate start again, and 'keep' maps on into the same map "
             "(nothing links across the jump) or 'reset' starts a new map", scope='session',
             choices=TIME_JUMP_ACTIONS),
    _assembler('free_space_from'),
    _assembler('default_free_confidence'),
    _setting('ir_topics', tuple(t.name for t in contract.IR_TOPICS),
             'the IR Range topics whose mean reading is gamma', scope='session'),
    _setting('ir_angles', contract.IR_ANGLES, 'where each IR sensor looks (rad from '
             "base_link's x axis, left positive), for the obstacle evidence of its hits; "
             'off when ir_topics has another number of sensors', scope='session'),
    _assembler('ir_offset'),
    _assembler('clamp_ranges'),
    _setting('person_gate', True, 'refuse a detection whose measured size (the cloud\'s span '
             'and top fields) is larger than a person can be: no observation, counted as '
             "'not_a_person', and the frame counts as unseen there (negative evidence); see "
             'msg_defs/person.py', scope='session'),
    _setting('person_max_span', DEFAULT_PERSON.max_span, "the widest person (m) across the "
             "camera's line of sight (the sim's persons: 0.2 m; a real person lying down: set "
             '2.0)', scope='session', low=0.0),
    _setting('person_max_top', DEFAULT_PERSON.max_top, 'the highest top of a person (m above '
             "the floor; the sim's: 0.25 m; real people sitting or kneeling: set 1.0, standing "
             '1.9)', scope='session', low=0.0),
    _setting('person_size_tolerance', DEFAULT_PERSON.tolerance, 'm allowed above '
             "person_max_span and person_max_top for the depth camera's error",
             scope='session', low=0.0),
    _setting('person_pixel_tolerance', DEFAULT_PERSON.pixel_tolerance, 'pixels allowed above '
             "them too, at the detection's range (an image measures a size to a pixel; needs "
             'camera_info)', scope='session', low=0.0),
    _setting('person_memory_radius', DEFAULT_PERSON.memory_radius, 'the size evidence of '
             'every view within this many m of a detection is summed to judge it (a view adds '
             'to the place within half of it), and a victim node within it of a refused '
             'detection measured larger than a person is refuted (inactive at once); 0 = each '
             'view alone, no refuting', scope='session', low=0.0),
    _setting('person_evidence_cap', DEFAULT_PERSON.evidence_cap, 'the most log-odds one view '
             'of a size larger than a person adds against one (in expected errors beyond a '
             "person's size, times the view's weight); a person-sized view adds its weight",
             scope='session', low=0.0),
    _setting('person_evidence_max', DEFAULT_PERSON.evidence_max, "the most log-odds a place's "
             'views add up to for a person, so that a few clear views larger than a person '
             'still outweigh many of a person-sized face', scope='session', low=0.0),
    _setting('person_edge_margin', DEFAULT_PERSON.edge_margin, 'pixels from the side edge of '
             'the image within which a person-sized view counts less (it may be cut), down '
             'to nothing when it touches the edge', scope='session', low=0.0),
    _assembler('person_class'),
    _setting('datum', (0.0,), '[lat, lon, alt] of the entrance; [0.0] = the first valid fix',
             scope='session'),
    _setting('reorder_window', 5.0, 'at most this many seconds of header time a message waits '
             'for slower topics, to be applied in stamp order (0 = arrival order; see '
             'csom_mapper/pipeline/session.py)', scope='session', low=0.0),
    _setting('detections_type', 'pointcloud', "the message of victim/detections: "
             "'pointcloud' (sensor_msgs/PointCloud2, our fields) or 'detection3d' "
             '(vision_msgs/Detection3DArray, docs/interfaces.md); offline tools read the '
             "bag's type", scope='node', choices=tuple(contract.DETECTION_FORMS)),
    _setting('input_qos', 'auto', "the inputs' QoS: 'auto' = reliable when every publisher "
             'is, else best effort (see csom_mapper/ros/mapper_node.py)', scope='node',
             choices=INPUT_QOS),
    _setting('marker_rate', contract.MARKERS.rate_hz or 2.0, 'csom/markers publish rate (Hz)',
             scope='node', low=0.0, low_open=True),
    _setting('publish_tf', False, 'broadcast map -> odom on /tf from the fused pose, at the rate '
             "of csom/pose (pose_source fused; off when AMCL or robot_localization publishes it)",
             scope='node'),
    _setting('graph_rate', contract.GRAPH_TOPIC.rate_hz or 1.0, 'csom/map/graph (the typed '
             'graph, transient local) publish rate when the map changed (Hz); 0 = off',
             scope='node', low=0.0),
    _setting('explore', False, "publish the exploring robot's next goal from the map's "
             'frontiers: csom/next_goal (PoseStamped, a NavigateToPose goal), its route on '
             'csom/next_goal_path (Path) and csom/exploration_finish (Bool), every '
             "explore_period s (pose_source fused; docs/exploration.md); off: none of them",
             scope='node'),
    _setting('explore_period', 1.0, 'explore: seconds (steady clock) between two goal '
             'updates', scope='node', low=0.0, low_open=True),
    _setting('map_file', '', "map JSON to load at start and autosave ('' = none)",
             scope='node'),
    _setting('autosave_period', 10.0, 'seconds (steady clock) between autosaves', scope='node',
             low=0.0, low_open=True),
    _setting('idle_flush', 0.5, 'seconds without input after which held messages are applied',
             scope='node', low=0.0, low_open=True),
    _setting('team', False, "team mode: every team_period s the map's delta goes to the team's "
             'base on team/out (csom_msgs/TeamPacket), acknowledged on team/ack, and the '
             "operator's decisions come back on team/decisions (docs/team.md); off: no team "
             'topic at all', scope='node'),
    _setting('team_robot', '', "this robot's name in the team ('' = the node's namespace, "
             'e.g. robot_1)', scope='node'),
    _setting('team_period', 1.0, 'team mode: seconds (steady clock) between deltas',
             scope='node', low=0.0, low_open=True),
    _setting('team_key_file', '', "team mode: the team key's file (every packet signed, "
             "HMAC-SHA256); '' = unsigned", scope='node'),
    _setting('team_epoch_file', '', "team mode: the boot epoch file, counted up at each start "
             "so that no packet number is used twice ('' = map_file's stem + .epoch; without "
             'a map_file the wall clock in seconds)', scope='node'),
    _setting('echo_every', 0, 'every n-th input, once applied, echo its stamp and the wall '
             'time it was applied (ns) on csom/processed, pairs in a std_msgs/Int64MultiArray '
             'every 0.1 s (latency benchmarks; 0 = off)', scope='node', low=0),
)
_BY_NAME: Final = {s.name: s for s in SETTINGS}
#: The person settings besides person_gate, and the PersonModel field each one sets.
PERSON_SETTINGS: Final = {'person_max_span': 'max_span', 'person_max_top': 'max_top',
                          'person_size_tolerance': 'tolerance',
                          'person_pixel_tolerance': 'pixel_tolerance',
                          'person_memory_radius': 'memory_radius',
                          'person_evidence_cap': 'evidence_cap',
                          'person_evidence_max': 'evidence_max',
                          'person_edge_margin': 'edge_margin'}


def setting(name: str) -> ParamSpec:
    """The spec of one setting (KeyError for a name that is none)."""
    return _BY_NAME[name]


def settings_of(scope: str) -> tuple[ParamSpec, ...]:
    """The settings of one scope ('session' or 'node'), in spec order."""
    return tuple(s for s in SETTINGS if s.scope == scope)


def check_settings(values: Mapping[str, Any]) -> dict[str, Any]:
    """The values checked and converted by their specs; ValueError names the first bad one.

    Only the names given are checked (any subset of SETTINGS); an unknown name is an error.
    """
    out = {}
    for name, value in values.items():
        if name not in _BY_NAME:
            raise ValueError(f'unknown setting {name!r} (known: {", ".join(_BY_NAME)})')
        out[name] = _BY_NAME[name].check(value)
    if 'datum' in out:
        datum_from(out['datum'])
    return out


def datum_from(value: tuple[float, ...]) -> tuple[float, float, float] | None:
    """The datum parameter as a session option: [lat, lon, alt], or [x] = None (first fix)."""
    bad = ValueError(f'datum must be [lat, lon, alt] or [0.0], got {list(value)}')
    if len(value) == 1:
        return None
    if len(value) != 3:
        raise bad
    lat, lon, alt = (float(v) for v in value)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise bad
    return (lat, lon, alt)


def person_model(values: Mapping[str, Any]) -> PersonModel | None:
    """The person settings (person_gate, person_max_span, ...) as the assembler's person
    model, None when person_gate is off; settings not given take their defaults."""
    v = {name: values.get(name, _BY_NAME[name].default)
         for name in ('person_gate', *PERSON_SETTINGS)}
    if not v['person_gate']:
        return None
    return PersonModel(**{field: float(v[name]) for name, field in PERSON_SETTINGS.items()})


def person_settings(model: PersonModel | None) -> dict[str, Any]:
    """The person settings of a person model (None: the gate off), as `person_model` reads
    them back."""
    if model is None:
        return {'person_gate': False}
    return {'person_gate': True,
            **{name: getattr(model, field) for name, field in PERSON_SETTINGS.items()}}


_SECTIONS: Final = (
    ('csom', 'The CSOM (CsomParams): a change at run time is validated as a whole; '
             'victim_position_mode is read-only.'),
    ('session', 'How messages become observations (read-only; csom replay reads them too).'),
    ('node', 'The live node alone (read-only; csom replay accepts them: they do not apply '
             'offline).'),
)


def parameters_yaml() -> str:
    """The text of config/mapper.yaml: every parameter with its default, help and range."""
    specs = (*CsomParams.specs(), *SETTINGS)
    lines = [
        '# mapper_node parameters (ros2 run csom_mapper mapper_node --ros-args --params-file '
        'config/mapper.yaml).',
        '# Generated by `csom params` from the spec (csom_mapper.core.params, '
        'csom_mapper.pipeline.settings):',
        '# change the spec, then regenerate; test/test_settings.py checks that they agree.',
        '/**:',
        '  ros__parameters:',
    ]
    for scope, title in _SECTIONS:
        lines += ['', f'    # --- {title}']
        for spec in (s for s in specs if s.scope == scope):
            bounded = spec.choices or spec.low is not None
            lines.append(f'    # {spec.description}' + (f' ({spec.allowed()})' if bounded else ''))
            lines.append(f'    {spec.name}: {_yaml_value(spec.default)}')
    return '\n'.join(lines) + '\n'


def parameters_help(specs: Iterable[ParamSpec], *, width: int = 92) -> str:
    """Every parameter with its type, default, allowed values and help: a node's --help."""
    lines = []
    for spec in specs:
        kind = (f'list of {(spec.item or str).__name__}' if spec.type is list
                else spec.type.__name__)
        default = 'unset' if spec.default is None else _yaml_value(spec.default)
        facts = [kind, f'default {default}']
        facts += [spec.allowed()] if spec.choices or spec.low is not None else []
        facts += ['read-only'] if spec.read_only else []
        lines.append(f'  {spec.name} ({"; ".join(facts)})')
        lines += textwrap.wrap(spec.description, width, initial_indent=' ' * 6,
                               subsequent_indent=' ' * 6)
    return '\n'.join(lines)


def nearest_name(name: str, known: Iterable[str]) -> str | None:
    """The known name most like `name` (a misspelt parameter's likely meaning), or None."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return close[0] if close else None


def _yaml_value(value: Any) -> str:
    """A default as YAML flow text (strings quoted, as ROS parameter files write them)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, tuple):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    text = repr(value)
    # YAML 1.1 (PyYAML, ROS parameter files) reads 5e-05 as a string: a float needs its dot
    return text.replace('e', '.0e', 1) if isinstance(value, float) and 'e' in text and (
        '.' not in text) else text
