# The numerical substructure's state at integration step i (published once d_{i+1} is known).
std_msgs/Header header      # stamp: test time (s)
uint32 step                 # integration step i
float64 step_time           # i * dt (s)
float64 displacement        # d_i (m)
float64 velocity            # v_i, central difference (m/s)
float64 acceleration        # a_i, central difference (m/s^2)
float64 ground_acceleration # ag_i (m/s^2)
float64 restoring_force     # R_i used by the integrator (N)
