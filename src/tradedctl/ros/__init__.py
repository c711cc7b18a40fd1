"""The only place that converts between ROS messages and library types.

Modules here may import rospy / genpy message classes; nothing else in
``src/tradedctl`` does.
"""
