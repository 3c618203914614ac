"""`csom param`'s names of the nodes there: from their parameter services as well."""

from __future__ import annotations

from csom_mapper.ros.param_client import serving_nodes


def test_the_nodes_serving_parameters_are_named_from_their_services() -> None:
    """NODE/get_parameters names NODE; other services and a bare suffix name nobody."""
    names = ['/mapcli/mapper_node/get_parameters', '/mapcli/mapper_node/set_parameters',
             '/sim_node/get_parameters', '/mapcli/csom/get_graph', '/get_parameters',
             '/robot_1/mapper_node/get_parameters_x']
    assert serving_nodes(names) == ['/mapcli/mapper_node', '/sim_node']
