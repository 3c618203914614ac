# A link between two nodes: evidence that one is reachable from the other.

uint32 a                       # node ids, a < b
uint32 b
uint32 evidence                # traversals (waypoints) or clear sightings (victims)
bool trusted                   # evidence at least the map's min_edge_evidence: used by routes
