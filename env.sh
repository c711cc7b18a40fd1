# source env.sh  -> a shell with the venv and the built catkin workspace:
# rosrun / roslaunch / rostest / python -m tradedctl... all work.
_TDC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -f "$_TDC_ROOT/.ws/devel/setup.bash" ]; then
  echo "tradedctl: not set up yet; run $_TDC_ROOT/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
source "$_TDC_ROOT/.venv/bin/activate"
source "$_TDC_ROOT/.ws/devel/setup.bash"
export ROS_HOME="${ROS_HOME:-$_TDC_ROOT/.ws/ros_home}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROS_HOME/log}"
export TRADEDCTL_CACHE="${TRADEDCTL_CACHE:-$_TDC_ROOT/.ws/cache}"
mkdir -p "$ROS_LOG_DIR" "$TRADEDCTL_CACHE"
unset _TDC_ROOT
