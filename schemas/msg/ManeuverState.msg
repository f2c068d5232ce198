# The maneuver executor's state, one message per control cycle.
uint8 PHASE_IDLE=0
uint8 PHASE_APPROACH=1
uint8 PHASE_SETTLE=2
uint8 PHASE_STATIC=3
uint8 PHASE_SLIDE=4
uint8 PHASE_ROTATE=5
uint8 PHASE_RETRACT=6
uint8 PHASE_ABORT=7
std_msgs/Header header
uint64 seq
int64 stamp_ns                 # host monotonic time of the control cycle
uint8 phase
int32 stroke_index             # -1 outside strokes
float64 stroke_direction_rad   # direction of the stroke in the sensor frame (NaN outside strokes)
float64[6] commanded_twist     # vx vy vz wx wy wz sent to the arm, base frame
float64 target_force_n
float64 measured_force_n
