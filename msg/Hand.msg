# One tracked hand: the fields of the Leap Motion driver's leap_motion/Hand
# that the intent model can use, same names and units (metres, radians, y up,
# z toward the user).
std_msgs/Header header
bool is_present
float32 confidence
float32 roll
float32 pitch
float32 yaw
geometry_msgs/Vector3 direction
geometry_msgs/Vector3 normal
float32 grab_strength
float32 pinch_strength
float32[] palm_velocity
geometry_msgs/Point palm_center
