# Calibrated values of one raw frame (same seq and stamp as /takktile/raw).
std_msgs/Header header
uint64 seq
float64[] pressure_kpa          # MPL115A2-compensated absolute pressure per alive barometer
float64[] pressure_zeroed_kpa   # pressure_kpa minus the tare taken at start or on request
float64[] temperature_c         # per barometer
