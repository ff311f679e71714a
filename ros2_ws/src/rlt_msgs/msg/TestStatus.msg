# State of one node of the test; every node publishes on the same topic.
uint8 STATE_STARTING=0      # configuring, waiting for peers
uint8 STATE_READY=1         # configured and connected, waiting to start
uint8 STATE_RUNNING=2
uint8 STATE_FINISHED=3      # completed; the specimen is at rest at its initial state
uint8 STATE_ABORTED=4       # stopped on an error (see message); the specimen is held at rest

uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time (s)
string source               # name of the publishing node
uint8 state                 # STATE_*
string method               # rlt | rtht
string clock                # accelerated | realtime
uint32 step                 # last completed integration step
uint32 total_steps
uint32 cycle
uint32 attempt
uint64 samples              # setpoint samples streamed or played so far
float64 test_time           # s
string message              # human-readable, one line
string config_hash          # sha256 (16 hex) of the parameters this node runs with and its run key (rlt_common.params.config_hash): a multi-host runner checks it
uint64 auth_sequence        # graph authentication (docs/multi_host.md): the publisher's id << 40 | 1, 2, ...; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
