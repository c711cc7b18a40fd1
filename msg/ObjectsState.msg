# All objects of one frame (as dbot_ros_msgs/ObjectsState)
int32 active_object_id
ObjectState[] objects_state
