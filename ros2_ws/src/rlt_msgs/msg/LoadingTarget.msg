# A displacement target computed by the numerical substructure for one integration step.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time at which the target became available (s)
uint32 step                 # integration step i, 1-based: this message carries d_i
uint32 total_steps          # N, number of integration steps in the test
float64 step_time           # i * dt: time of this step in the excitation record (s)
float64 displacement        # target d_i at the interface degree of freedom (m)
float64 compute_time        # wall-clock time the numerical model spent on this step (s)
float64 emulated_delay      # emulated computational delay charged for this step (s); 0 if none
uint64 auth_sequence        # graph authentication (docs/multi_host.md): 1, 2, ... per publisher and topic; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
