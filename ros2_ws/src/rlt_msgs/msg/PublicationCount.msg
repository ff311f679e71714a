# What one node published on each of its topics, announced once when the node ends (after every reliable
# reader has acknowledged its data). The recorder compares these counts with what the bag holds.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: wall-clock time of the announcement
string node                 # fully qualified name of the publishing node
string[] topics             # fully qualified topic names
uint64[] counts             # messages published on topics[k]
bool complete               # true when every reliable reader acknowledged every message in time
string[] dropped_topics     # topics on which this node received messages of another session (another run in
uint64[] dropped_counts     # its ROS domain) and dropped them unread: how many on dropped_topics[k]
bool authenticated          # this node tagged and checked the graph's messages with the run key (key_file)
string[] refused_topics     # topics on which this node refused messages of its own session: unauthenticated
uint64[] refused_unauthenticated  # (no tag, a wrong one) and replayed (a tag seen before), per refused_topics[k]
uint64[] refused_replayed
uint64 auth_sequence        # graph authentication (docs/multi_host.md): the publisher's id << 40 | 1, 2, ...; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
