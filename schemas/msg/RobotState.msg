# One RTDE sample of the arm. Pose, twist and wrench come from the same controller package, so they
# share one message; the controller's own timestamp travels alongside the host stamp.
# header.stamp: controller sample time mapped onto the host clock (wall clock anchored at trial start).
std_msgs/Header header
uint64 seq                 # host sample sequence number, from 0
float64 controller_time_s  # RTDE `timestamp`: seconds since the controller started
int64 receive_ns           # host monotonic clock at receipt
int64 sample_ns            # controller time mapped onto the host monotonic clock
float64[6] tcp_pose        # x y z [m], rx ry rz rotation vector [rad], base frame
float64[6] tcp_speed       # vx vy vz [m/s], wx wy wz [rad/s], base frame
float64[6] tcp_force       # Fx Fy Fz [N], Tx Ty Tz [N m], from the force source
