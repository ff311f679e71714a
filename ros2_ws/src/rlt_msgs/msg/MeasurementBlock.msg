# Measurements for one SetpointBlock, sample by sample, with the same indexing.
# Each entry is read at its sample's tick, before that sample's command acts (a causal controller).
# For a held block there is one entry per array, read at the block's last sample.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time of the first sample in the block (s)
uint32 cycle
uint32 attempt
uint8 phase                 # SetpointBlock.PHASE_*
uint64 sample_index
uint32 cycle_sample
uint32 sample_count
bool held
bool end_of_cycle
bool end_of_test
bool aborted                # SetpointBlock.aborted
uint32 underruns            # real time: samples of this block not in the actuator's buffer at their tick,
                            # played as a hold of the previous command (0: played as commanded)
float64[] displacement      # measured actuator displacement (m)
float64[] velocity          # measured actuator velocity (m/s)
float64[] force             # measured specimen restoring force (N)
uint64 auth_sequence        # graph authentication (docs/multi_host.md): 1, 2, ... per publisher and topic; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
