# A victim as the operator sees it: where, how sure, and the way to it from the entrance.

uint32 id                      # its node id in the graph
uint8 state                    # GraphNode's STATE_* constants
geometry_msgs/Point position   # m, in the array's header frame
float64[9] position_covariance # m^2, row-major x, y, z; all 0 when not estimated
float64 confidence             # detection confidence in [0, 1]
float64 support                # accumulated detection evidence
uint32 hits                    # detections this node won
string[] seen_by               # the robots whose detections made it (empty: this robot)
builtin_interfaces/Time first_seen
builtin_interfaces/Time last_seen
bool has_geodetic
float64 latitude               # deg, WGS 84; NaN without a datum
float64 longitude              # deg
float64 altitude               # m
bool has_route
float64 route_length           # m along the trusted graph from the entrance; NaN without a route
uint32[] route_node_ids        # entrance first, this victim last
