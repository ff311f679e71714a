# How far the recorder has written the streams it is asked to pace (accelerated mode): the restart node
# keeps at most restart_node.record_window blocks of each stream ahead of what is in the bag, so a slow
# recorder slows the test instead of losing messages. Also which nodes' statuses are in the bag: the start
# gate arms the actuator only once the recorder has its status in hand (its writers have matched the recorder).
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: wall-clock time of the report
string[] topics             # fully qualified topic names
uint64[] recorded           # messages of topics[k] written to the bag so far
string[] heard              # the nodes whose statuses are in the bag, in the order they came
uint64 auth_sequence        # graph authentication (docs/multi_host.md): the publisher's id << 40 | 1, 2, ...; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
