# TrackStatus.msg: how far the depth still supports each tracked object
std_msgs/Header header          # the stamp of the depth frame it judges
string[] names
float32[] confidence            # 0..1, comparable across objects and trackers
bool[] lost                     # true: this pose is no longer supported by the depth
float32[] seconds_unsupported   # 0 while supported
