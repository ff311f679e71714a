# Liveness of one node of the graph: published every heartbeat_period by each node, from a thread of its
# own (a long computation in the node's executor does not silence it). A peer silent for heartbeat_timeout
# is lost: the watching node stops the test with the specimen at rest.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: wall-clock time of sending
string source               # name of the publishing node
uint64 sequence             # 0, 1, 2, ... per node
uint8 state                 # the node's TestStatus.STATE_*; a node that has finished says so last
float64 busy_for            # s this node may be silent from now on: it starts a computation that can hold Python's GIL
                            # (an OpenSeesPy step), so its heartbeat thread cannot run; 0: none
