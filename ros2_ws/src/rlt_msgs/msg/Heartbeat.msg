# Liveness of one node of the graph: published every heartbeat_period by each node, from a thread of its
# own (a long computation in the node's executor does not silence it). A peer silent for heartbeat_timeout
# is lost: the watching node stops the test with the specimen at rest.
std_msgs/Header header      # stamp: wall-clock time of sending
string source               # name of the publishing node
uint64 sequence             # 0, 1, 2, ... per node
uint8 state                 # the node's TestStatus.STATE_*; a node that has finished says so last
