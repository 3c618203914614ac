# One packet of the team radio (csom_mapper/core/team_link.py), either way: a robot's delta
# to its base, the base's acknowledgement or the operator's decisions back to a robot.
# Every packet of the protocol is a header, a robot, two numbers and a body, so one type and
# one conversion (msg_defs/team_packets.py) carry all three kinds to the same bytes: the
# HMAC tag, over the packet's bytes, verifies after the trip.

uint8 KIND_DELTA=1
uint8 KIND_ACK=2
uint8 KIND_DECISIONS=3

uint8 version     # the protocol's version (team_link.LINK_VERSION); another is refused
uint8 kind        # KIND_*
string robot      # the robot it is from (a delta) or for (an ack, decisions): 1-32 UTF-8 bytes
uint32 epoch      # a delta: the robot's boot epoch; an ack, decisions: the base's
uint32 sequence   # a delta: its sequence in the epoch; an ack, decisions: the base's count
uint8[] payload   # a delta: one chunk (team_delta.py); an ack: flags, epoch, applied, held;
                  # decisions: their entries (team_link.py)
uint8[] tag       # HMAC-SHA256 of the packet's bytes before it (32 bytes); empty: unsigned
