# Baxter's end-effector command (baxter_core_msgs/EndEffectorCommand; the same fields
# and constants, so the same md5 sum: a real Baxter's gripper accepts it). Published
# by scripts/gripper_relay on /robot/end_effector/<side>_gripper/command.
uint32 id
string command
# commands the gripper knows (no comments after a string constant: they would be its value)
string CMD_NO_OP = no_op
string CMD_SET = set
string CMD_CONFIGURE = configure
string CMD_REBOOT = reboot
string CMD_RESET = reset
string CMD_CALIBRATE = calibrate
string CMD_CLEAR_CALIBRATION = clear_calibration
string CMD_PREPARE_TO_GRIP = prepare_to_grip
string CMD_GRIP = grip
string CMD_RELEASE = release
string CMD_GO = go
string CMD_STOP = stop
# JSON arguments, e.g. {"position": 0.0} for go (0 = closed, 100 = open)
string args
# echoed in the state once the gripper handled the command
string sender
uint32 sequence
