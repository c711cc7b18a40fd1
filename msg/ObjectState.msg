# One tracked object (as dbot_ros_msgs/ObjectState); pose in the depth image frame,
# velocity per second.
string name
ObjectOri ori
geometry_msgs/PoseStamped pose
geometry_msgs/TwistStamped velocity
