"""The operator's victim controls as RViz interactive markers: pure functions.

No interactive_markers library is on PyPI, so the mapper speaks the protocol from its
messages (visualization_msgs). This module builds and reads them; the server that publishes
and answers is csom_mapper.ros.victim_server. The conventions are those of the ROS 2
interactive_markers server and client (the library RViz's display is built on):

- Namespace `csom/victims`: the server publishes InteractiveMarkerUpdate on `.../update`,
  takes InteractiveMarkerFeedback on `.../feedback` and serves GetInteractiveMarkers on
  `.../get_interactive_markers` (msg_defs.contract).
- Sequence numbers: the server starts at 0 and numbers each UPDATE one more than the last;
  GetInteractiveMarkers answers every marker now and the number they are as of. A client
  applies the updates numbered above that and asks again when it sees a gap.
- No KEEP_ALIVE updates: ROS 2 clients ignore them (and warn once); a client notices a
  server gone by its service.
- `server_id` is the server node's fully qualified name (informative; clients keep one
  connection per namespace).

One marker per reported victim (active or confirmed), named `victim_<id>`, in the map frame
at the node. It has one MENU control, always visible, holding the victim's shape (per state:
`STYLES`) and a text label (id, state, confidence, support), and three top-level menu
entries, ids 1-3: `Confirm`, `Discard`, `Reset` (`MENU`). A MENU_SELECT feedback on
`victim_<id>` with one of those ids is that command for node <id> (`parse_feedback`); the
server takes it for any victim node, shown or not, so `csom victim reset` can bring back a
discarded one, which has no marker.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any, Final, NamedTuple

from msg_defs.builders import build_header
from msg_defs.markers import TEXT_COLOUR, Colour, build_marker
from msg_defs.types import MessageTypes

__all__ = [
    'MENU',
    'STYLES',
    'MarkerStyle',
    'VictimCommand',
    'build_marker_update',
    'build_menu_feedback',
    'build_victim_marker',
    'marker_name',
    'parse_feedback',
    'victim_label',
]

#: Menu entry id -> (title, command of ConstructiveSOM.victim_command).
MENU: Final = {1: ('Confirm', 'confirm'), 2: ('Discard', 'discard'), 3: ('Reset', 'reset')}
_ENTRY_OF: Final = {command: entry for entry, (_, command) in MENU.items()}
_NAME: Final = re.compile(r'victim_(0|[1-9][0-9]*)')
_VISUALIZATION_MSGS = 'visualization_msgs/msg/'
# InteractiveMarkerFeedback / MenuEntry / InteractiveMarkerControl / Update constants; the
# rosbags classes carry them too, but numbers keep this module free of either world.
MENU_SELECT: Final = 2
_FEEDBACK: Final = 0  # MenuEntry.FEEDBACK
_MENU_MODE: Final = 1  # InteractiveMarkerControl.MENU
_UPDATE: Final = 1  # InteractiveMarkerUpdate.UPDATE
_SIZE: Final = 0.3  # m, the shape's size (the map's victim nodes are 0.2 m: this one encloses it)


class MarkerStyle(NamedTuple):
    """How a victim state is drawn: Marker type name and colour."""

    shape: str
    colour: Colour


#: Per victim state: shape and colour. Only active and confirmed victims get a marker; the
#: others are here so that a server showing more states needs no new table.
STYLES: Final = {
    'candidate': MarkerStyle('SPHERE', Colour(1.0, 0.85, 0.2, 0.6)),
    'active': MarkerStyle('SPHERE', Colour(1.0, 0.45, 0.0, 0.9)),
    'inactive': MarkerStyle('SPHERE', Colour(0.5, 0.5, 0.5, 0.5)),
    'confirmed': MarkerStyle('CUBE', Colour(0.1, 0.8, 0.2, 0.9)),
    'discarded': MarkerStyle('CUBE', Colour(0.6, 0.1, 0.1, 0.6)),
}


class VictimCommand(NamedTuple):
    """An operator's command on a victim node, as a feedback message carried it."""

    node_id: int
    command: str


def marker_name(node_id: int) -> str:
    """The interactive marker name of victim node `node_id` ('victim_7')."""
    return f'victim_{int(node_id)}'


def victim_label(node_id: int, state: str, confidence: float, support: float) -> str:
    """The text over a victim's marker: its id, state, confidence and support."""
    return f'victim {node_id}: {state}\nconf {confidence:.2f} support {support:.1f}'


def build_victim_marker(T: MessageTypes, stamp_ns: int, frame_id: str, *, node_id: int,
                        position: Sequence[float], state: str, confidence: float,
                        support: float) -> Any:
    """visualization_msgs/InteractiveMarker of one victim (see the module docstring)."""
    style = STYLES.get(state)
    if style is None:
        raise ValueError(f'no marker style for victim state {state!r} (known: '
                         f'{", ".join(STYLES)})')
    header = build_header(T, stamp_ns, frame_id)
    pos = tuple(float(v) for v in position[:3])
    shape = build_marker(T, header, ns='', marker_id=0,
                         marker_type=getattr(T.Marker, style.shape), scale=(_SIZE,) * 3,
                         colour=style.colour)
    label = build_marker(T, header, ns='', marker_id=1, marker_type=T.Marker.TEXT_VIEW_FACING,
                         position=(0.0, 0.0, _SIZE + 0.15), scale=(0.0, 0.0, 0.12),
                         colour=TEXT_COLOUR,
                         text=victim_label(node_id, state, confidence, support))
    control = T.get(_VISUALIZATION_MSGS + 'InteractiveMarkerControl')(
        name='menu', orientation=T.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_mode=0, interaction_mode=_MENU_MODE, always_visible=True,
        markers=[shape, label], independent_marker_orientation=False,
        description=f'victim {node_id}')
    entry = T.get(_VISUALIZATION_MSGS + 'MenuEntry')
    return T.get(_VISUALIZATION_MSGS + 'InteractiveMarker')(
        header=header,
        pose=T.Pose(position=T.Point(x=pos[0], y=pos[1], z=pos[2]),
                    orientation=T.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        name=marker_name(node_id), description=f'victim {node_id} ({state})', scale=_SIZE,
        menu_entries=[entry(id=i, parent_id=0, title=title, command='',
                            command_type=_FEEDBACK) for i, (title, _) in MENU.items()],
        controls=[control])


def build_marker_update(T: MessageTypes, server_id: str, seq_num: int, markers: Iterable[Any],
                        erases: Iterable[str]) -> Any:
    """visualization_msgs/InteractiveMarkerUpdate (type UPDATE): markers added or changed and
    the names of those erased, numbered `seq_num`."""
    return T.get(_VISUALIZATION_MSGS + 'InteractiveMarkerUpdate')(
        server_id=server_id, seq_num=int(seq_num), type=_UPDATE, markers=list(markers),
        poses=[], erases=list(erases))


def build_menu_feedback(T: MessageTypes, node_id: int, command: str, *,
                        client_id: str = '') -> Any:
    """The InteractiveMarkerFeedback RViz sends when the operator picks `command`'s entry in
    victim `node_id`'s menu (what `csom victim` publishes)."""
    if command not in _ENTRY_OF:
        raise ValueError(f'unknown victim command {command!r} (use one of '
                         f'{", ".join(_ENTRY_OF)})')
    return T.get(_VISUALIZATION_MSGS + 'InteractiveMarkerFeedback')(
        header=build_header(T, 0, ''), client_id=client_id, marker_name=marker_name(node_id),
        control_name='menu', event_type=MENU_SELECT,
        pose=T.Pose(position=T.Point(x=0.0, y=0.0, z=0.0),
                    orientation=T.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        menu_entry_id=_ENTRY_OF[command], mouse_point=T.Point(x=0.0, y=0.0, z=0.0),
        mouse_point_valid=False)


def parse_feedback(msg: Any) -> VictimCommand | str:
    """The command a feedback message carries, or why it carries none (a pose update, a
    mouse event, another server's marker, an unknown menu entry)."""
    event = int(msg.event_type)
    if event != MENU_SELECT:
        return f'event type {event} is no menu selection'
    match = _NAME.fullmatch(str(msg.marker_name))
    if match is None:
        return f'marker {msg.marker_name!r} is no victim_<id>'
    entry = MENU.get(int(msg.menu_entry_id))
    if entry is None:
        return f'menu entry {int(msg.menu_entry_id)} of {msg.marker_name} is none of ' \
               f'{", ".join(f"{i} {t}" for i, (t, _) in MENU.items())}'
    return VictimCommand(int(match.group(1)), entry[1])
