"""rosbag2 reading and writing with rosbags (MCAP and sqlite3), no DDS.

May import: the core and the formats (no rclpy: the recorder node that feeds the writer
lives in `csom_mapper.ros`).
"""

from csom_mapper.bags.errors import BagError

__all__ = ['BagError']
