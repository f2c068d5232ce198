# The 100 Hz synchronised record: one per TakkTile frame of the recorded unit, with the robot state
# at that frame's time. header.stamp: the frame's host receive time (wall clock anchored).
uint8 SYNC_INTERPOLATE=0
uint8 SYNC_LAST=1
std_msgs/Header header
uint64 seq                       # sync sample index, from 0
uint64 takktile_seq              # seq of the /takktile/raw frame this sample holds
uint64 robot_seq                 # seq of the latest robot sample at or before the frame time
int64 stamp_ns                   # host monotonic time of the frame
uint8 sync_mode                  # SYNC_INTERPOLATE or SYNC_LAST
bool robot_valid                 # false when no robot sample was usable (device lost)
int64 robot_age_ns               # frame time minus the time of robot_seq's sample (>= 0)
int64 robot_skew_ns              # frame time minus the time the robot values represent (0 when bracketed)
float64[6] pressure_kpa          # the unit's six barometers, channel order 0..5 (top 5 4 3, bottom 0 1 2)
float64[6] pressure_zeroed_kpa
float64[6] pressure_zeroed_counts  # Padc minus the tare Padc (negative under load, like takktile_ros "calibrated")
float64[6] temperature_c
float64[6] tcp_pose              # x y z rx ry rz, base frame
float64[6] tcp_speed             # vx vy vz wx wy wz, base frame
float64[6] tcp_force             # Fx Fy Fz Tx Ty Tz
