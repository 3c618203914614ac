"""csom_mapper: a constructive self-organizing map of waypoints and victims (no rclpy here)."""

from csom_mapper.observation import NodeClass, Observation

__all__ = ['NodeClass', 'Observation']
