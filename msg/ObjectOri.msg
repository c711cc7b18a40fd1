# Where an object's mesh lives (as dbot_ros_msgs/ObjectOri):
# file <rospack find package>/<directory>/<name>; empty package: directory is a path.
string package
string directory
string name
