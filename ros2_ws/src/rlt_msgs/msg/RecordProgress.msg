# How far the recorder has written the streams it is asked to pace (accelerated mode): the restart node
# keeps at most restart_node.record_window blocks of each stream ahead of what is in the bag, so a slow
# recorder slows the test instead of losing messages.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: wall-clock time of the report
string[] topics             # fully qualified topic names
uint64[] recorded           # messages of topics[k] written to the bag so far
