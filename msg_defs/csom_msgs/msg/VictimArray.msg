# The victims a map reports (candidates not yet shown are left out).

std_msgs/Header header
Victim[] victims
