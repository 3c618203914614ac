"""The CSOM's parameters: one frozen, validated dataclass, with the range of every value.

Defaults are in metres and suit a world of ~1 m wide corridors explored by a ~0.2 m robot
(the paper's Khepera in a debris maze). The paper gives no values; these are this project's:

- waypoint_insertion_distance 0.5 m: about two robot lengths, half a corridor, so a corridor
  gets a chain of waypoints and a junction gets one per branch.
- victim_insertion_distance 1.0 m: two people closer than a metre are one victim node.
- learning_rate 0.1 (Kohonen's alpha), neighbour_factor 0.5 (h for a node one hop away,
  h = neighbour_factor ** hops), vicinity_hops 1 and vicinity_radius 1.5 m (a neighbour
  farther than that from the winner is not moved, however it is linked).
- victim_confidence_threshold 0.3: weaker detections are counted and ignored.
- fix_hits 20 and fix_confidence 0.6: a node won 20 times with average confidence >= 0.6 is
  fixed for good.
- link_radius 1.2 m (> waypoint_insertion_distance, so consecutive winners on a walk link)
  and victim_link_radius 3.0 m (about the camera's useful range): the farthest two nodes may
  be apart and still be linked by one piece of evidence.
- victim_body_radius 0.25 m: the IR sees the person too, and a victim node (the mean of the
  surface points the camera saw) lies on the body, so the hits within this of the node are
  the body, not a wall between the robot and the person: the last 0.25 m of a line of sight
  is not checked against obstacle evidence. The sim's people are 0.1 m cylinders 5 cm from a
  wall; a person lying on the floor wants about half a body length.
- max_step 0.5 m: consecutive waypoint observations farther apart than this are a GPS jump
  (a slow robot with fixes at >= 1 Hz and ~0.1 m noise moves well under 0.5 m between two),
  and the transition adds no evidence: a jump never links, even within link_radius. Only
  for untracked poses (`Observation.tracked` False: pose_source 'gps', 'pose', 'odometry');
  the fused estimate says itself when it jumped (issue 9: at 0.3 m GPS alone its ordinary
  steps passed 0.5 m and cut the map in two).
- min_edge_evidence 1: edges with less evidence are kept but not used by the Kohonen vicinity
  or the graph queries. Not 2, on purpose: a count cannot tell a jump from a walk (a jump
  there and back is two transitions of one edge), while a corridor walked there and back
  leaves many edges with one transition each (the way back inserts nodes in the gaps the way
  out left, as the winner is dragged along). The max_step filter keeps jumps out; raise this
  for a robot whose position source is noisier than its step.
- victim_position_mode 'projected' (the default: the detection's bearing and range applied to
  the robot pose; the paper assumes a detector that returns the person's coordinates) or
  'robot' (the paper's experiments: a victim is where the robot stood); read by the message
  layer, stored here so a map file records how it was made.
- Victim lifecycle (issue 10, `csom_mapper.core.victims` has the rules): a detection adds its
  confidence to its node's support, capped at victim_support_max 10 (hector_object_tracker's
  active support); a node is `active` from victim_activation_support 0.75 (one clear
  detection, a person filling most of the image; weaker ones add up, and a flicker that the
  next frames do not see is taken back by negative evidence) and `inactive` below
  victim_inactive_support 0.5; in view and unseen it loses victim_negative_support 0.5 per
  camera frame (hector's negative_support), within victim_view_min_range 0.1 m to
  victim_view_range 1.6 m (hector's 0.1-1.6 m: a person there fills enough of the image to be
  detected) and victim_view_margin 0.1 rad inside the frustum's edges (yaw error, a person
  half out of the image); the sight line must cross no IR hit and the map's route from the
  robot's waypoint to the node be at most victim_view_route_factor 1.5 times their straight
  distance (plus the waypoint insertion distance): a longer one says the graph knows of
  something between, none that it knows nothing.
  Two victim nodes closer than victim_merge_radius 1.0 m after an update are one person and
  merge (the victim insertion distance: two people closer than a metre are one node anyway); a
  detection within discard_radius 2.0 m of a discarded node (the DARPA SubT teams' ~2 m)
  creates nothing until such detections add up to victim_discard_support 6.0 (eight times the
  activation support: several frames of clear sightings).
"""

from __future__ import annotations

import array
import builtins
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

__all__ = ['FREE_SPACE_SOURCES', 'POSE_SOURCES', 'VICTIM_POSITION_MODES', 'CsomParams',
           'ParamSpec', 'ParamValue']

# The choices of the settings that name a way of mapping, here so that every layer above
# (msg_defs' assembler, the pipeline's settings, the node) reads the one list.
VICTIM_POSITION_MODES: tuple[str, ...] = ('robot', 'projected')
POSE_SOURCES: tuple[str, ...] = ('fused', 'gps', 'odometry', 'pose')
FREE_SPACE_SOURCES: tuple[str, ...] = ('ir', 'pose')

ParamValue = int | float | str
"""The value of a CSOM parameter once checked: int, float or str as its field says."""

#: The grids of the map must stay grids: an insertion distance of 5e-324 m has an infinite
#: inverse (OverflowError in the index), an obstacle_cell of 1e-300 m made the first step
#: sweep 10^600 cells (the node hung). A step marks about (chord_tolerance / obstacle_cell)^2
#: cells, so the obstacle grid is at least 1 mm and chord_tolerance / 50.
MIN_INSERTION_DISTANCE = 1e-6
MIN_OBSTACLE_CELL = 1e-3
MAX_CHORD_CELLS = 50


class ParamSpec(NamedTuple):
    """What a parameter is and what it may be: enough for a ROS ParameterDescriptor.

    `type` is bool, int, float, str, or list (of `item`: str or float); `low` and `high`
    bound a number (None: unbounded on that side), `choices` a string. `read_only`: fixed
    for a run (a live change is refused). `scope` says who reads it: 'csom' (CsomParams);
    csom_mapper.pipeline.settings adds 'session' and 'node'.
    """

    name: str
    type: type
    # Any: a setting's default is a bool, number, string, tuple or None as its `type` says;
    # the spec itself is what checks it (`check`)
    default: Any
    low: float | None
    high: float | None
    low_open: bool
    description: str
    choices: tuple[str, ...] = ()
    read_only: bool = False
    scope: str = 'csom'
    item: builtins.type | None = None

    def allowed(self) -> str:
        """The allowed values in words, for error messages."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.type is list:
            return 'a list of ' + {str: 'strings', float: 'numbers'}[self.item or str]
        if self.type is bool:
            return 'true or false'
        if self.type is str:
            return 'a string'
        kind = 'an integer' if self.type is int else 'a number'
        if self.low is None:
            return kind
        if self.high is None:
            return f'{">" if self.low_open else ">="} {self.low:g}'
        left = '(' if self.low_open else '['
        return f'{kind} in {left}{self.low:g}, {self.high:g}]'

    def check(self, value: Any) -> Any:
        """The value converted to the parameter's type (a list becomes a tuple), or
        ValueError naming the parameter and what it may be."""
        bad = ValueError(f'{self.name} must be {self.allowed()}, got {value!r}')
        try:
            if self.type is list:
                if isinstance(value, str) or not isinstance(value, (Sequence, array.array)):
                    raise TypeError
                return tuple(_scalar(self.item or str, v) for v in value)
            value = _scalar(self.type, value)
        except TypeError:
            raise bad from None
        if self.choices and value not in self.choices:
            raise bad
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise bad
        if self.high is not None and value > self.high:
            raise bad
        return value


@dataclass(frozen=True, slots=True)
class CsomParams:
    """Every tunable of the constructive SOM; a bad value raises ValueError with its range."""

    waypoint_insertion_distance: float = dataclasses.field(
        default=0.5, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'a waypoint observation farther than this (m) from '
                                       'every waypoint creates a new waypoint'})
    victim_insertion_distance: float = dataclasses.field(
        default=1.0, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'a victim observation farther than this (m) from every '
                                       'victim creates a new victim'})
    learning_rate: float = dataclasses.field(
        default=0.1, metadata={'low': 0.0, 'high': 1.0, 'low_open': True,
                               'text': "Kohonen's alpha: the winner moves this fraction of "
                                       'the way to the observation'})
    neighbour_factor: float = dataclasses.field(
        default=0.5, metadata={'low': 0.0, 'high': 1.0, 'low_open': False,
                               'text': 'h of a node k hops from the winner is '
                                       'neighbour_factor ** k'})
    vicinity_hops: int = dataclasses.field(
        default=1, metadata={'low': 0, 'high': 10, 'low_open': False,
                             'text': 'graph hops (over trusted edges) of the Kohonen '
                                     'vicinity; 0 = winner only'})
    vicinity_radius: float = dataclasses.field(
        default=1.5, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'a neighbour farther than this (m) from the winner is '
                                       'not updated'})
    victim_confidence_threshold: float = dataclasses.field(
        default=0.3, metadata={'low': 0.0, 'high': 1.0, 'low_open': False,
                               'text': 'victim observations below this confidence are counted '
                                       'and ignored'})
    fix_hits: int = dataclasses.field(
        default=20, metadata={'low': 1, 'high': 1_000_000_000, 'low_open': False,
                              'text': 'a node won at least this many times (with fix_confidence) '
                                      'becomes fixed'})
    fix_confidence: float = dataclasses.field(
        default=0.6, metadata={'low': 0.0, 'high': 1.0, 'low_open': False,
                               'text': 'a node with this average confidence or more (and '
                                       'fix_hits) becomes fixed'})
    link_radius: float = dataclasses.field(
        default=1.2, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'consecutive waypoint winners closer than this (m) add '
                                       'evidence to their edge; must exceed '
                                       'waypoint_insertion_distance'})
    victim_link_radius: float = dataclasses.field(
        default=3.0, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'a victim seen from a waypoint closer than this (m) adds '
                                       'evidence to their edge'})
    victim_body_radius: float = dataclasses.field(
        default=0.25, metadata={'low': 0.0, 'high': 10.0, 'low_open': False,
                                'text': 'obstacle hits within this (m) of a victim node are '
                                        "the person's body: they neither block nor refute "
                                        'its line of sight'})
    max_step: float = dataclasses.field(
        default=0.5, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'a move between consecutive waypoint observations longer '
                                       'than this (m) is a GPS jump: it links nothing (poses '
                                       "other than 'fused', which reports its own jumps)"})
    chord_tolerance: float = dataclasses.field(
        default=0.1, metadata={'low': 0.0, 'high': 100.0, 'low_open': False,
                               'text': 'a move from one waypoint to another links them only if '
                                       'the robot crossed within this (m) of their segment, '
                                       'else a waypoint is inserted where it crossed; about '
                                       'the robot radius; 0 = off'})
    obstacle_cell: float = dataclasses.field(
        default=0.05, metadata={'low': 0.0, 'high': 10.0, 'low_open': False,
                                'text': 'cell (m) of the grid of range-sensor hits; a segment '
                                        'through a cell with a hit neither links nor wins; '
                                        '0 = off'})
    min_edge_evidence: int = dataclasses.field(
        default=1, metadata={'low': 1, 'high': 1_000_000, 'low_open': False,
                             'text': 'edges with less evidence are kept but not trusted by the '
                                     'vicinity and the graph queries'})
    victim_support_max: float = dataclasses.field(
        default=10.0, metadata={'low': 0.0, 'high': 1e6, 'low_open': True,
                                'text': "a victim node's support never exceeds this (each "
                                        'detection adds its confidence)'})
    victim_activation_support: float = dataclasses.field(
        default=0.75, metadata={'low': 0.0, 'high': 1e6, 'low_open': True,
                               'text': 'a candidate or revived victim with this support or '
                                       'more is active (reported)'})
    victim_inactive_support: float = dataclasses.field(
        default=0.5, metadata={'low': 0.0, 'high': 1e6, 'low_open': False,
                               'text': 'a victim whose support falls below this after negative '
                                       'evidence is inactive (kept, not reported); below '
                                       'victim_activation_support'})
    victim_negative_support: float = dataclasses.field(
        default=0.5, metadata={'low': 0.0, 'high': 1e6, 'low_open': False,
                               'text': 'support a victim node loses per camera frame that has '
                                       'it in view and no detection near it; 0 = no negative '
                                       'evidence'})
    victim_view_min_range: float = dataclasses.field(
        default=0.1, metadata={'low': 0.0, 'high': 100.0, 'low_open': False,
                               'text': 'negative evidence only for victim nodes at least this '
                                       'far (m) from the camera'})
    victim_view_range: float = dataclasses.field(
        default=1.6, metadata={'low': 0.0, 'high': 100.0, 'low_open': True,
                               'text': 'negative evidence only for victim nodes at most this '
                                       'far (m) from the camera, where a person is surely '
                                       'detected; above victim_view_min_range'})
    victim_view_margin: float = dataclasses.field(
        default=0.1, metadata={'low': 0.0, 'high': 1.5, 'low_open': False,
                               'text': "negative evidence only this far (rad) inside the "
                                       "camera frustum's edges"})
    victim_view_route_factor: float = dataclasses.field(
        default=1.5, metadata={'low': 1.0, 'high': 100.0, 'low_open': False,
                               'text': "negative evidence only when the map's route from the "
                                       "robot's waypoint to the node is at most this times "
                                       'their straight distance (+ '
                                       'waypoint_insertion_distance)'})
    victim_merge_radius: float = dataclasses.field(
        default=1.0, metadata={'low': 0.0, 'high': 100.0, 'low_open': False,
                               'text': 'two victim nodes closer than this (m) after an update '
                                       'are one person and merge (the lower id stays); 0 = '
                                       'never'})
    discard_radius: float = dataclasses.field(
        default=2.0, metadata={'low': 0.0, 'high': 100.0, 'low_open': False,
                               'text': 'a detection this close (m) to a discarded victim '
                                       'creates no node unless victim_discard_support is '
                                       'passed'})
    victim_discard_support: float = dataclasses.field(
        default=6.0, metadata={'low': 0.0, 'high': 1e6, 'low_open': True,
                               'text': 'the support that detections near a discarded victim '
                                       'must add up to before they make a new node; at least '
                                       'victim_activation_support'})
    victim_position_mode: str = dataclasses.field(
        default='projected', metadata={'choices': VICTIM_POSITION_MODES, 'read_only': True,
                                   'text': "'robot': a victim is where the robot stood (the "
                                           "paper); 'projected': bearing and range applied"})

    def __post_init__(self) -> None:
        for spec in self.specs():
            value = getattr(self, spec.name)
            object.__setattr__(self, spec.name, spec.check(value))
        if not self.link_radius > self.waypoint_insertion_distance:
            raise ValueError(
                f'link_radius must exceed waypoint_insertion_distance '
                f'({self.waypoint_insertion_distance:g}), got {self.link_radius:g}'
            )
        if not self.victim_inactive_support < self.victim_activation_support:
            raise ValueError(
                f'victim_inactive_support must be below victim_activation_support '
                f'({self.victim_activation_support:g}), got {self.victim_inactive_support:g}')
        if not self.victim_activation_support <= self.victim_support_max:
            raise ValueError(
                f'victim_activation_support must be at most victim_support_max '
                f'({self.victim_support_max:g}), got {self.victim_activation_support:g}')
        if not self.victim_discard_support >= self.victim_activation_support:
            raise ValueError(
                f'victim_discard_support must be at least victim_activation_support '
                f'({self.victim_activation_support:g}), got {self.victim_discard_support:g}')
        if not self.victim_view_min_range < self.victim_view_range:
            raise ValueError(
                f'victim_view_range must exceed victim_view_min_range '
                f'({self.victim_view_min_range:g}), got {self.victim_view_range:g}')
        for name in ('waypoint_insertion_distance', 'victim_insertion_distance'):
            if getattr(self, name) < MIN_INSERTION_DISTANCE:
                raise ValueError(f'{name} must be at least {MIN_INSERTION_DISTANCE:g} m, got '
                                 f'{getattr(self, name):g}')
        finest = max(MIN_OBSTACLE_CELL, self.chord_tolerance / MAX_CHORD_CELLS)
        if self.obstacle_cell != 0.0 and self.obstacle_cell < finest:
            raise ValueError(
                f'obstacle_cell must be 0 (off) or at least {finest:g} m (1 mm, and '
                f'chord_tolerance / {MAX_CHORD_CELLS}), got {self.obstacle_cell:g}'
            )

    @classmethod
    def specs(cls) -> tuple[ParamSpec, ...]:
        """Name, type, default, range and description of every parameter, in field order."""
        out = []
        for f in dataclasses.fields(cls):
            md = f.metadata
            ftype = {'float': float, 'int': int, 'str': str}[str(f.type)]
            assert f.default is not dataclasses.MISSING, f.name  # every field has a default
            out.append(ParamSpec(
                name=f.name, type=ftype, default=f.default, low=md.get('low'),
                high=md.get('high'), low_open=bool(md.get('low_open', False)),
                description=md['text'], choices=tuple(md.get('choices', ())),
                read_only=bool(md.get('read_only', False)),
            ))
        return tuple(out)

    def to_dict(self) -> dict[str, ParamValue]:
        """Plain values by name, in field order (the map file's `params`)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> CsomParams:
        """Build from a mapping; unknown names are an error (a typo must not pass silently)."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(
                f'unknown parameter(s) {", ".join(unknown)} (known: {", ".join(names)})'
            )
        return cls(**dict(values))

    def replace(self, **changes: object) -> CsomParams:
        """A copy with some values changed, validated like a new one."""
        return self.from_dict({**self.to_dict(), **changes})


def _scalar(kind: type, value: Any) -> Any:
    """`value` as `kind` (bool, str, int, or a finite float); TypeError when it is not one."""
    if kind is bool or kind is str:
        if not isinstance(value, kind):
            raise TypeError
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError
    if kind is int:
        if isinstance(value, float) and not value.is_integer():  # also inf and nan
            raise TypeError
        return int(value)
    try:
        value = float(value)
    except OverflowError:  # an int beyond float (10**400 from a JSON file)
        raise TypeError from None
    if not math.isfinite(value):
        raise TypeError
    return value
