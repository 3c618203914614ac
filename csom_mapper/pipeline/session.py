"""One mapping run: messages in, a map out. Shared by the live node and offline replay.

`MappingSession` owns an `ObservationAssembler` (msg_defs: messages -> observations) and a
`ConstructiveSOM`, and counts what happened to every message: used, rejected (per reason),
ignored. The mapper node calls `handle` from its subscription callbacks; `csom replay`
calls it in bag order: there is no second implementation to drift.

Order: DDS keeps each topic in order but not the order *between* topics (and a node may
drain one topic's backlog before another's); a bag's log times are receive times. The
assembler's result depends on that order (which pose a set of IR readings is placed at),
so the session does not apply messages as they arrive. It holds them and applies them
sorted by (header stamp, channel, sensor key, arrival within the topic) once every input
(those in `expected_inputs` from the start, any other once it has spoken) has delivered
a stamp at least as new (a watermark: nothing older can
still come from a topic whose stamps rise), or once the message is `reorder_window`
seconds of header time older than the newest stamp (a topic that fell silent must not
hold the map back forever). An expected input that has not spoken once a whole window of
header time has passed is taken as absent (a GPS-only robot under 'fused' has no odometry
and no IMU) and no longer holds the watermark. Any interleaving of the same per-topic
streams therefore gives the same sequence, hence the same map, live or offline. `flush`
applies what is held (end of a bag, an input gone quiet, shutdown). A message whose stamp
cannot be read is applied at once (its parser rejects it).

Time going back: an input whose header time steps back by more than TIME_JUMP_NS (1 s) has
restarted (a restarted sim, `bag_play --loop`). The session applies what it holds, records
the jump (`time_jumps`, in `summary`), and starts its reorder state and its pose estimate
again, keeping the datum and the counts; the map maps on (`on_time_jump: keep`, nothing links
across the jump) or starts again (`reset`). Without this the new stream's fixes would all be
refused by the pose filter (time went backwards) and its observations placed at a stale pose.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from csom_mapper.core.errors import CsomError
from csom_mapper.core.observation import CameraSighting, ObstacleSighting
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.wall_heading import WallHeading
from csom_mapper.core.wall_map import WallMap
from csom_mapper.pipeline.pose_filter import PoseEstimate, PoseFilter, PoseFilterParams
from csom_mapper.pipeline.settings import (
    PERSON_SETTINGS,
    check_settings,
    datum_from,
    person_model,
    person_settings,
    setting,
    settings_of,
)
from csom_mapper.pipeline.twist_odometry import OdometryFields
from msg_defs.assembler import AssemblerOptions, ObservationAssembler
from msg_defs.parsers import Rejection, stamp_ns
from msg_defs.person import PersonModel

#: An input whose header time goes back by more than this restarted (a sim, a looping bag):
#: one topic's stamps rise (DDS keeps a topic's order), so a step back of a second is no
#: reordering; see MappingSession._restart_stream.
TIME_JUMP_NS = 1_000_000_000

# The kinds of input a session understands; a channel names how a message is parsed.
# 'camera_info' before 'detections': a frame's CameraInfo is applied before its cloud.
CHANNELS = ('gps', 'odometry', 'pose', 'imu', 'heading', 'range', 'camera_info', 'detections')
_RANK = {name: rank for rank, name in enumerate(CHANNELS)}
# the person model of the default settings
_DEFAULT_PERSON = person_model({})


def release_until(last: dict[Any, int], newest_ns: int, first_ns: int, window_ns: int) -> int:
    """The reorder window's watermark (ns): held messages up to it can go. The oldest of each
    expected input's newest stamp (`last`, -1 for one not heard yet), or the window behind
    the newest stamp if that is later. An expected input silent for a whole window of header
    time is absent (a GPS-only run has no odometry): it no longer holds back the others."""
    water = min(last.values())
    if water < 0 and newest_ns - first_ns >= window_ns:
        water = min((v for v in last.values() if v >= 0), default=water)
    return max(water, newest_ns - window_ns)


def ir_keys_from(names: Sequence[str]) -> tuple[str, ...]:
    """IR sensor keys from topic names: the last path element ('ir/front_0' -> 'front_0')."""
    return tuple(name.rstrip('/').rsplit('/', 1)[-1] for name in names)


@dataclass(frozen=True, slots=True)
class SessionOptions:
    """How messages become observations (not CSOM parameters: those are CsomParams).

    The session settings of csom_mapper.pipeline.settings, as the session uses them: the
    defaults are theirs, and an option holding a setting's value as it is is checked by its
    spec. `from_settings` builds one from parameter values, `with_settings` changes some.
    """

    pose_source: str = setting('pose_source').default
    free_space_from: str = setting('free_space_from').default
    default_free_confidence: float = setting('default_free_confidence').default
    ir_keys: tuple[str, ...] = ir_keys_from(setting('ir_topics').default)
    datum: tuple[float, float, float] | None = datum_from(setting('datum').default)
    clamp_ranges: bool = setting('clamp_ranges').default
    reorder_window: float = setting('reorder_window').default
    gps_fallback_sigma: float = setting('gps_fallback_sigma').default
    yaw_fallback_sigma: float = setting('yaw_fallback_sigma').default
    imu_mode: str = setting('imu_mode').default
    imu_relative: bool = setting('imu_relative').default
    gyro_arw: float = setting('gyro_arw').default
    gyro_scale_error: float = setting('gyro_scale_error').default
    gyro_bias_sigma: float = setting('gyro_bias_sigma').default
    gyro_bias_walk: float = setting('gyro_bias_walk').default
    gps_only_speed_noise: float = setting('gps_only_speed_noise').default
    gps_bias_share: float = setting('gps_bias_share').default
    gps_bias_tau: float = setting('gps_bias_tau').default
    gps_share_window: int = setting('gps_share_window').default
    wall_heading: str = setting('wall_heading').default
    wall_axis: float = setting('wall_axis').default
    wall_position: bool = setting('wall_position').default
    odometry_fields: str = setting('odometry_fields').default
    odometry_speed_scale: float = setting('odometry_speed_scale').default
    odometry_speed_scale_auto: bool = setting('odometry_speed_scale_auto').default
    on_time_jump: str = setting('on_time_jump').default
    ir_angles: tuple[float, ...] = setting('ir_angles').default
    ir_offset: float = setting('ir_offset').default
    person_class: str = setting('person_class').default
    # the person model (msg_defs.person); None = no gate
    person: PersonModel | None = _DEFAULT_PERSON
    # (channel, key) of the inputs to wait for from the start (others count once they speak);
    # None: the pose source, the IR sensors (free space from IR) and the detections
    expected_inputs: tuple[tuple[str, str | None], ...] | None = None

    def __post_init__(self) -> None:
        """The options that hold a setting's value as it is, checked by its spec."""
        for name in _AS_SET:
            object.__setattr__(self, name, setting(name).check(getattr(self, name)))

    @classmethod
    def from_settings(cls, values: Mapping[str, Any]) -> SessionOptions:
        """From session setting values by name (ROS parameters, a parameter file, options);
        those not given take their defaults. A bad value raises ValueError naming it."""
        return cls().with_settings(values)

    def with_settings(self, values: Mapping[str, Any]) -> SessionOptions:
        """A copy with the session settings given by name applied: ir_topics give the IR keys,
        datum goes through datum_from and the person settings make the person model (those
        not given are this one's). A bad value raises ValueError naming it; node settings
        are checked and not used."""
        given = check_settings(values)
        changes: dict[str, Any] = {name: given[name] for name in _AS_SET if name in given}
        if 'ir_topics' in given:
            changes['ir_keys'] = ir_keys_from(given['ir_topics'])
        if 'datum' in given:
            changes['datum'] = datum_from(given['datum'])
        person = {name: given[name] for name in ('person_gate', *PERSON_SETTINGS)
                  if name in given}
        if person:
            changes['person'] = person_model({**person_settings(self.person), **person})
        return dataclasses.replace(self, **changes)


# The options that hold a session setting's value as it is (datum is datum_from's result).
_AS_SET = tuple(f.name for f in dataclasses.fields(SessionOptions)
                if f.name in {s.name for s in settings_of('session')} and f.name != 'datum')


class MappingSession:
    """Feed messages by channel; read the map, the counts and the rejections."""

    def __init__(self, params: CsomParams | None = None,
                 options: SessionOptions | None = None, *,
                 som: ConstructiveSOM | None = None) -> None:
        self.options = options or SessionOptions()
        self.som = som if som is not None else ConstructiveSOM(params or CsomParams())
        if som is not None and params is not None:
            self.set_params(params)  # a loaded map keeps the victim mode it was built with
        self.received: Counter[str] = Counter()
        self.used: Counter[str] = Counter()
        self.observations: Counter[str] = Counter()
        # header time going back (see _restart_stream): one entry per jump
        self.time_jumps: list[dict[str, Any]] = []
        self._held: list[tuple[int, int, str, int, str, Any, str | int | None]] = []
        self._seq = itertools.count()
        self._newest_ns = 0
        self._first_ns: int | None = None  # the first stamp held
        self._last_ns: dict[tuple[str, str], int] = {}  # newest stamp of each input
        self._new_window()
        self._window_ns = round(self.options.reorder_window * 1e9)
        self._new_assembler()

    def _new_window(self) -> None:
        """The reorder state of a new stream: no stamp heard yet, and the inputs known to come
        hold the watermark until they speak (or the window passes)."""
        self._newest_ns = 0
        self._first_ns = None
        self._last_ns.clear()
        for channel, key in self.expected_inputs():
            self._last_ns[(channel, str(key or ''))] = -1

    def expected_inputs(self) -> tuple[tuple[str, str | None], ...]:
        """The (channel, key) inputs that hold the watermark from the start: the options'
        `expected_inputs`, else the pose source's, the IR sensors' (free space from IR) and
        the detections. ValueError for an unknown channel."""
        o = self.options
        inputs = o.expected_inputs
        if inputs is None:
            ir = [('range', k) for k in o.ir_keys] if o.free_space_from == 'ir' else []
            # 'fused' waits for the fixes, the odometry and the IMU, whose order changes the
            # estimate (in a GPS-only run odometry never speaks: messages wait the window)
            pose: list[tuple[str, str | None]] = (
                [('gps', None), ('odometry', None), ('imu', None)] if o.pose_source == 'fused'
                else [(o.pose_source, None)])
            inputs = (*pose, *ir, ('detections', None))
        for channel, _ in inputs:
            if channel not in _RANK:
                raise ValueError(f'unknown channel {channel!r} in expected_inputs')
        return tuple(inputs)

    def _new_assembler(self) -> None:
        o = self.options
        datum = o.datum if o.datum is not None else self.som.datum
        # the session keeps the filter it hands the assembler, to read its full estimate
        self._pose_filter = PoseFilter(PoseFilterParams(
            gps_bias_share=o.gps_bias_share, gps_bias_tau=o.gps_bias_tau,
            gps_share_window=o.gps_share_window, gps_only_speed_noise=o.gps_only_speed_noise,
            gyro_arw=o.gyro_arw, gyro_scale_error=o.gyro_scale_error,
            gyro_bias_sigma=o.gyro_bias_sigma, gyro_bias_walk=o.gyro_bias_walk)
        ) if o.pose_source == 'fused' else None
        self.odometry_fields = (OdometryFields(o.odometry_fields,
                                               speed_scale=o.odometry_speed_scale,
                                               auto_scale=o.odometry_speed_scale_auto)
                                if o.pose_source == 'fused' else None)
        self.assembler = ObservationAssembler(AssemblerOptions(
            pose_source=o.pose_source, victim_mode=self.som.params.victim_position_mode,
            ir_keys=o.ir_keys, datum=datum, free_space_from=o.free_space_from,
            default_free_confidence=o.default_free_confidence, clamp_ranges=o.clamp_ranges,
            gps_fallback_sigma=o.gps_fallback_sigma, yaw_fallback_sigma=o.yaw_fallback_sigma,
            imu_mode=o.imu_mode, imu_relative=o.imu_relative,
            ir_angles=o.ir_angles if len(o.ir_angles) == len(o.ir_keys) else (),
            ir_offset=o.ir_offset, person=o.person, person_class=o.person_class,
        ), pose_estimator=self._pose_filter, odometry_fields=self.odometry_fields,
            wall_heading=None if o.wall_heading == 'off' else WallHeading(
                axis_deg=o.wall_axis if o.wall_heading == 'axis' else None,
                as_state=o.wall_heading == 'auto_state'),
            wall_map=WallMap() if o.wall_position else None)

    @property
    def rejections(self) -> dict[str, int]:
        """Rejected messages by reason (msg_defs.parsers.REASONS), sorted by reason."""
        return self.assembler.rejections.as_dict()

    def pose_estimate(self) -> PoseEstimate | None:
        """The pose filter's latest estimate, as of the messages applied (not those held).

        None unless pose_source is 'fused' and the filter is initialised (the datum known
        at the first input, or a first fix): before that x, y are no map position.
        """
        if self._pose_filter is None:
            return None
        estimate = self._pose_filter.state()
        return estimate if estimate.initialised else None

    def map_from_odom(self) -> tuple[float, float, float] | None:
        """The pose (x, y, yaw) of the odometry frame in the map's: the TF map -> odom, by
        robot_localization's division of labour (the odometry driver sends odom -> base_link).
        None unless fused, initialised, with odometry."""
        if self._pose_filter is None or self.pose_estimate() is None:
            return None
        pose = self._pose_filter.map_from_odom()
        return None if pose is None else (pose.x, pose.y, pose.yaw)

    @property
    def held(self) -> int:
        """Messages received but not yet applied (inside the reorder window)."""
        return len(self._held)

    def handle(self, channel: str, msg: Any, key: str | int | None = None) -> int:
        """Take one message, apply those the reorder window releases; the observations applied.

        Never raises for a bad message: a rejection is counted. `key` names the IR sensor
        for the 'range' channel.
        """
        if channel not in _RANK:
            raise ValueError(f'unknown channel {channel!r} (known: {", ".join(CHANNELS)})')
        self.received[channel] += 1
        try:
            stamp = stamp_ns(msg.header)
        except (AttributeError, TypeError, ValueError, OverflowError):
            return self._apply(channel, msg, key)
        skey = str(key or '')
        source = (channel, skey)
        last = self._last_ns
        applied = 0
        newest = last.get(source, -1)  # -1: not heard yet (a damaged stamp may be negative)
        if newest >= 0 and stamp < newest - TIME_JUMP_NS:
            applied = self._restart_stream(source, newest, stamp)
        if stamp > last.get(source, -1):
            last[source] = stamp
        if self._window_ns == 0:
            return applied + self._apply(channel, msg, key)
        heapq.heappush(self._held, (stamp, _RANK[channel], skey, next(self._seq),
                                    channel, msg, key))
        self._newest_ns = max(self._newest_ns, stamp)
        if self._first_ns is None:
            self._first_ns = stamp
        return applied + self._release(release_until(last, self._newest_ns, self._first_ns,
                                                     self._window_ns))

    def _restart_stream(self, source: tuple[str, str], newest_ns: int, stamp: int) -> int:
        """Header time went back in one input: a restarted sim or a looping bag.

        What is held (the old stream) is applied first, then the reorder state and the pose
        estimate start again (the datum and the counts are kept, and the first observation
        of the new stream links nothing to the last of the old); with on_time_jump 'reset'
        the map starts again too. Returns the observations applied from the old stream.
        """
        applied = self._release(None)
        self.time_jumps.append({'input': ':'.join(filter(None, source)),
                                'from_s': newest_ns / 1e9, 'to_s': stamp / 1e9})
        if self.options.on_time_jump == 'reset':
            self.som.reset()
        self._new_window()
        previous, fields = self.assembler, self.odometry_fields
        self._new_assembler()
        self.assembler.continue_from(previous)
        if fields is not None and self.odometry_fields is not None:
            self.odometry_fields.continue_from(fields)
        return applied

    def flush(self) -> int:
        """Apply every held message, in order; returns observations applied."""
        return self._release(None)

    def _release(self, until_ns: int | None) -> int:
        applied = 0
        held = self._held
        while held and (until_ns is None or held[0][0] <= until_ns):
            _, _, _, _, channel, msg, key = heapq.heappop(held)
            applied += self._apply(channel, msg, key)
        return applied

    def _apply(self, channel: str, msg: Any, key: str | int | None) -> int:
        assembler = self.assembler
        if channel == 'gps':
            result = assembler.on_navsatfix(msg)
        elif channel == 'odometry':
            result = assembler.on_odometry(msg)
        elif channel == 'pose':
            result = assembler.on_pose(msg)
        elif channel == 'imu':
            result = assembler.on_imu(msg)
        elif channel == 'heading':
            result = assembler.on_heading(msg)
        elif channel == 'range':
            result = assembler.on_range(key if key is not None else 0, msg)
        elif channel == 'camera_info':
            result = assembler.on_camera_info(msg)
        else:
            result = assembler.on_detections(msg)
        if isinstance(result, Rejection):
            return 0
        self.used[channel] += 1
        if channel in ('odometry', 'pose') and channel == self.options.pose_source:
            self._adopt_frame(msg)
        if self.som.datum is None and assembler.datum is not None:
            self.som.set_datum(tuple(assembler.datum))
        applied = 0
        for obs in result:
            try:
                if isinstance(obs, ObstacleSighting):
                    self.som.see_obstacles(obs.points)
                    continue
                if isinstance(obs, CameraSighting):  # negative evidence
                    self.som.look(obs.view, obs.points, obs.stamp)
                    if obs.refuted:
                        self.som.refute(obs.refuted, obs.refute_radius, obs.stamp)
                    continue
                self.som.observe(obs)
            except CsomError as exc:  # validated upstream; kept so a callback never raises
                assembler.rejections.add(Rejection('observation_invalid', str(exc)))
                continue
            self.observations[obs.kind.value] += 1
            applied += 1
        return applied

    def _adopt_frame(self, msg: Any) -> None:
        """A map built from odometry or poses is in their frame (REP 105: 'odom', ...).

        Taken from the first pose of a new map; a map that has grown keeps its frame.
        """
        frame = str(getattr(msg.header, 'frame_id', '') or '').lstrip('/')
        if frame and frame != self.som.frame and len(self.som) == 1:
            self.som.set_frame(frame)

    def set_params(self, params: CsomParams) -> None:
        """A live parameter change; the victim position mode is fixed for a session's life."""
        mode = self.som.params.victim_position_mode
        if params.victim_position_mode != mode:
            raise ValueError(f'victim_position_mode cannot change from {mode!r} to '
                             f'{params.victim_position_mode!r} for this map: it would mix '
                             'victims placed two ways (start a new map for the new mode)')
        self.som.set_params(params)

    def reset(self) -> None:
        """Back to the single fixed entrance; counters start again, the datum is kept.

        The datum stays: the entrance is where it is, wherever the robot is now, and
        taking the next fix as a new datum would shift every new node.
        """
        self.som.reset()
        self._held.clear()
        self._new_window()
        self.received.clear()
        self.used.clear()
        self.observations.clear()
        self.time_jumps.clear()
        self._new_assembler()

    def summary(self) -> dict[str, Any]:
        """Counts for reports (replay.json, diagnostics): messages, observations, the map."""
        stats = self.som.stats
        return {
            'received': dict(sorted(self.received.items())),
            'held': len(self._held),
            'used': dict(sorted(self.used.items())),
            'rejected': self.rejections,
            'observations': dict(sorted(self.observations.items())),
            'nodes': stats['nodes'],
            'waypoints': stats['waypoints'],
            'victims': stats['victims'],
            'edges': stats['edges'],
            'trusted_edges': stats['trusted_edges'],
            'time_jumps': len(self.time_jumps),
            'odometry': self.odometry_report(),
            'imu': self.imu_report(),
            'heading': self.heading_report(),
            'walls': self.walls_report(),
        }

    def walls_report(self) -> dict[str, Any]:
        """The wall heading (`wall_heading`): walls seen, the headings the fused pose took
        from them and refused, the building's axis and its sigma (deg, None until learnt; a
        given axis is exact, a learnt one the filter's state); empty when off."""
        finder = self.assembler.wall_heading
        if finder is None or self._pose_filter is None:
            return {}
        counts = self._pose_filter.counters()
        held = self._pose_filter.wall_axis()  # a learnt axis, as the filter now holds it
        axis = finder.axis if held is None else held[0]
        offsets = {} if self.assembler.wall_map is None else {
            'seen_again': self.assembler.wall_map.matched,
            'offsets_accepted': counts.wall_offset_accepted,
            'offsets_rejected': counts.wall_offset_rejected}
        return {'walls': finder.walls, 'accepted': counts.wall_accepted,
                'rejected': counts.wall_rejected, **offsets,
                'axis_deg': None if axis is None else round(math.degrees(axis), 3),
                # given axes are exact; learnt and kept ('auto'), their error is unknown
                'axis_sigma_deg': (0.0 if self.options.wall_heading == 'axis' else None)
                if held is None else round(math.degrees(math.sqrt(held[1])), 3)}

    def heading_report(self) -> dict[str, int]:
        """The magnetometer headings the fused pose took and refused (its gate); empty
        before any."""
        if self._pose_filter is None:
            return {}
        counts = self._pose_filter.counters()
        if not counts.heading_accepted + counts.heading_rejected:
            return {}
        return {'accepted': counts.heading_accepted, 'rejected': counts.heading_rejected}

    def imu_report(self) -> dict[str, Any]:
        """How the fused pose takes the IMU (`mode`, fixed at its first message) and the IMU
        messages by how they were taken (msg_defs.assembler); empty before any IMU."""
        usage = self.assembler.imu_usage
        mode = self.assembler.imu_use
        if mode is None and not usage:
            return {}
        return {'mode': mode or '', **dict(sorted(usage.items()))}

    def odometry_report(self) -> dict[str, Any]:
        """Which Odometry fields the fused pose uses and how many messages were used so
        (csom_mapper/pipeline/twist_odometry.py); empty unless 'fused' has had odometry."""
        fields = self.odometry_fields
        if fields is None or not fields.counts:
            return {}
        return fields.report()

    def odometry_choices(self) -> list[str]:
        """What was chosen about the Odometry's fields, each choice once, in order (the node
        logs them, replay prints them)."""
        return [] if self.odometry_fields is None else list(self.odometry_fields.said)

    def input_choices(self) -> list[str]:
        """Every choice made about the inputs so far, each once: the Odometry's fields and
        the IMU's mode (the node logs each once, replay prints them)."""
        return [*self.odometry_choices(), *self.assembler.notes]

