# The restoring force of the experimental substructure at target d_i, returned to the numerical node.
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time of the sample at which the force was measured (s)
uint32 step                 # integration step i
float64 force               # R_i (N)
float64 displacement        # measured displacement at that sample (m)
float64 velocity            # measured velocity at that sample (m/s)
float64 command             # commanded displacement at that sample, = d_i (m)
uint32 attempts             # loading attempts needed for this step (1 = accepted at once)
float64 repeatability_error # normalised RMS force difference vs the previous cycle (-); NaN if not judged
bool flagged                # attempts were exhausted and the force was accepted per the policy
float64 window              # restart window W of the load that gave the force (s); 0: a full restart from t = 0
float64 window_check_error  # this step's window check: |R_W - R_longer| / max(|R_longer|, F_floor) (-); NaN: none
uint32 window_checks_failed # window checks at this step that disagreed (each doubled the window)
uint32 repeats              # loads of this step the repeatability judgment repeated (attempts - 1, less the window
                            # checks' loads and the reloads with a longer window)
# Compensation of the loading system's lag (docs/compensation.md); bags recorded before it lack these fields.
string compensation         # the compensator the load's commands came from: none, inverse or ilc
float64 tracking_rms        # rms(x - p) over the load's history part, p its desired path (m); without
                            # compensation p is the command (the targets' interpolation)
float64 desired_rms         # rms(p - d_0) there (m)
uint32 tracking_samples     # the samples of that history part
float64 model_natural_frequency  # the compensator's model for that load: wn (rad/s); NaN without compensation
float64 model_damping_ratio      # zeta (-); NaN without compensation
float64 model_delay              # tau (s); NaN without compensation
uint32 fit_step             # the step whose load gave the latest identification so far; 0: none yet
float64 fit_natural_frequency    # that fit's wn (rad/s); NaN: none
float64 fit_natural_frequency_std  # its standard deviation (rad/s)
float64 fit_damping_ratio        # zeta (-)
float64 fit_damping_ratio_std
float64 fit_delay                # tau (s)
float64 fit_delay_std
bool fit_confident          # within the confidence bounds: the compensator uses it
float64 compensator_time    # wall time of the compensator for that load: its commands and its learning (s)
uint32 replays              # loads of this step played again because the compensator had changed their commands
uint64 auth_sequence        # graph authentication (docs/multi_host.md): 1, 2, ... per publisher and topic; 0: none
uint8[32] auth_tag          # HMAC-SHA256, with the run key's key of this topic, of the CDR serialization of every
                            # field before this one (so it must stay the last field); zeros: unauthenticated
