# A block of consecutive actuator setpoints at the sample period (1 kHz by default).
# Accelerated runs send many samples per block; real-time streaming sends one sample per block.
# A held block (held = true) carries one command value that stays constant for sample_count samples.
uint8 PHASE_LOAD=0          # restart loading: the whole target history from the initial state; RTHT: a ramp
uint8 PHASE_RESET=1         # static return to the initial state
uint8 PHASE_WAIT=2          # hold while the next target is computed (or the fixed period elapses)

uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time of the first sample in the block (s)
uint32 cycle                # RLT: the step i whose history this cycle loads; RTHT: the step being ramped to
uint32 attempt              # 1-based attempt of this cycle (a failed repeatability check repeats it)
uint8 phase                 # PHASE_*
uint64 sample_index         # index of the first sample counted from the start of the test
uint32 cycle_sample         # index of the first sample counted from the start of the cycle
uint32 sample_count         # number of samples this block covers
bool held                   # true: command[0] is held for sample_count samples
bool end_of_cycle           # the last block of this cycle's attempt
bool end_of_test            # the last block of the test; it leaves the specimen at its initial state
bool aborted                # the test has been aborted: this block is part of the bounded return to rest
float64 sample_period       # s
float64[] command           # commanded displacement (m): sample_count values, or one value if held
uint64 auth_sequence        # graph authentication (docs/multi_host.md): 1, 2, ... per publisher and topic; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
