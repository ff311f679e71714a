# The numerical substructure's state at integration step i (published once d_{i+1} is known).
uint64 session              # the run's session id (rlt run draws it; 0: none). First field of every rlt_msgs message,
                            # so a raw reader finds it at bytes 4..12 of the CDR (after the encapsulation header)
std_msgs/Header header      # stamp: test time (s)
uint32 step                 # integration step i
float64 step_time           # i * dt (s)
float64 displacement        # d_i (m)
float64 velocity            # v_i, central difference (m/s)
float64 acceleration        # a_i, central difference (m/s^2)
float64 ground_acceleration # ag_i (m/s^2)
float64 restoring_force     # R_i used by the integrator (N)
