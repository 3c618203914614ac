# A node of the map: a waypoint (free space the robot reached from the entrance) or a victim
# (a detected person).

uint8 KIND_WAYPOINT=0
uint8 KIND_VICTIM=1

# victim_state of a waypoint is STATE_NONE; a victim's is one of the others
uint8 STATE_NONE=0
uint8 STATE_CANDIDATE=1
uint8 STATE_ACTIVE=2
uint8 STATE_INACTIVE=3
uint8 STATE_CONFIRMED=4
uint8 STATE_DISCARDED=5

uint32 id
uint8 kind
geometry_msgs/Point position   # m, in the graph's header frame
uint32 hits                    # observations this node won
float64 confidence             # a victim's detection confidence in [0, 1]; 0 for a waypoint
bool fixed                     # the entrance and prior nodes do not move
uint8 victim_state
