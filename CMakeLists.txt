cmake_minimum_required(VERSION 3.10)
project(tradedctl)

find_package(catkin REQUIRED COMPONENTS
  message_generation std_msgs geometry_msgs sensor_msgs trajectory_msgs std_srvs actionlib_msgs)

catkin_python_setup()

add_message_files(FILES ObjectOri.msg ObjectState.msg ObjectsState.msg Hand.msg Intent.msg
  TrackStatus.msg TradedControlStatus.msg JointTolerance.msg
  # baxter_core_msgs' gripper messages (not in Debian): the same fields, the same md5 sums
  EndEffectorCommand.msg EndEffectorState.msg)
add_service_files(FILES RunObjectTracker.srv RunMultiObjectTracker.srv FindObjects.srv
  PlanGrasp.srv ExecuteTrajectory.srv SetObjectPose.srv)
# control_msgs 1.5's FollowJointTrajectory (Debian has no control_msgs): identical text, identical md5 sums
add_action_files(FILES FollowJointTrajectory.action)
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs trajectory_msgs actionlib_msgs)

catkin_package(CATKIN_DEPENDS message_runtime std_msgs geometry_msgs sensor_msgs
  trajectory_msgs std_srvs actionlib_msgs)

# Every node in scripts/ (one thin adapter per file) is installed with the
# workspace's python in its shebang.
file(GLOB TRADEDCTL_NODES LIST_DIRECTORIES false RELATIVE ${PROJECT_SOURCE_DIR} scripts/*)
catkin_install_python(PROGRAMS ${TRADEDCTL_NODES}
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY launch config meshes models
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB TRADEDCTL_ROSTESTS RELATIVE ${PROJECT_SOURCE_DIR} test/*.test)
  foreach(T ${TRADEDCTL_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
