"""The browser view of the live map (`csom view`): its state, web server and page; no rclpy.

`model` turns what the ROS side hears (the map from csom/get_graph, the pose, the sim's
ground truth, /diagnostics) into the JSON the page draws, and checks an operator's command on
a copy of the map as `csom victim` does; `server` is the aiohttp application that serves the
page, its assets (`static/`, package data) and that JSON, and hands commands and downloads to
a `Backend` (the ROS adapter csom_mapper.ros.view_node). May import core, formats, msg_defs.
"""

from typing import Final

__all__ = ['MIN_TOKEN_LENGTH']

#: The shortest view token accepted (characters): `secrets.token_urlsafe(24)` gives 32. Here,
#: not in `server`, so that a command line can check a token file without aiohttp.
MIN_TOKEN_LENGTH: Final = 16
