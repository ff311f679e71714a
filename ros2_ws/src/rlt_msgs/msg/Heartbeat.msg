# Liveness of one node of the graph: published every heartbeat_period by each node, from a thread of its
# own (a long computation in the node's executor does not silence it). A peer silent for heartbeat_timeout
# is lost: the watching node stops the test with the specimen at rest. Silence is counted only while the
# watcher runs and hears heartbeats (its own, looped back, and the others'): a stalled host is no lost node
# (rlt_common.liveness).
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: wall-clock time of sending
string source               # name of the publishing node
uint64 sequence             # 0, 1, 2, ... per node
uint8 state                 # the node's TestStatus.STATE_*; a node that has finished says so last
float64 busy_for            # s this node may be silent from now on: it starts a computation that can hold Python's GIL
                            # (an OpenSeesPy step), so its heartbeat thread cannot run; 0: none
string host                 # the publisher's kernel boot id: a watcher of the same host may look at its process
uint32 pid                  # the publisher's process id
uint64 process_start        # its start time (clock ticks after boot): with pid, it names one process
uint64 auth_sequence        # graph authentication (docs/multi_host.md): the publisher's id << 40 | 1, 2, ...; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
