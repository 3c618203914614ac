# The whole map: its nodes and edges, in header.frame_id (REP 105 `map`, ENU metres around the
# datum when has_datum).

std_msgs/Header header
bool has_datum
float64 datum_latitude         # deg, WGS 84; NaN without a datum
float64 datum_longitude        # deg
float64 datum_altitude         # m
GraphNode[] nodes
GraphEdge[] edges
