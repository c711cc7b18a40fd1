# Baxter's end-effector state (baxter_core_msgs/EndEffectorState; the same fields and
# constants, so the same md5 sum), /robot/end_effector/<side>_gripper/state.
time timestamp
uint32 id
# the uint8 flags below are tristate
uint8 STATE_FALSE = 0
uint8 STATE_TRUE = 1
uint8 STATE_UNKNOWN = 2
uint8 enabled
uint8 calibrated
uint8 ready
uint8 moving
uint8 gripping
uint8 missed
uint8 error
uint8 reverse
# percent of the travel: 0 = closed, 100 = open
float32 position
float32 POSITION_CLOSED = 0.0
float32 POSITION_OPEN = 100.0
# percent of the maximum force
float32 force
float32 FORCE_MIN = 0.0
float32 FORCE_MAX = 100.0
# JSON: other state
string state
# the last command handled: its command, sender and sequence
string command
string command_sender
uint32 command_sequence
