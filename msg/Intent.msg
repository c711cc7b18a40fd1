# The intent estimate for one hand frame
std_msgs/Header header
string[] object_names
float32[] object_probabilities
string[] directions
float32[] direction_probabilities
string object_name
string direction
uint32 consecutive
bool goal_identified
