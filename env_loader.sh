#!/usr/bin/env bash
# roslaunch <machine env-loader="/path/to/tradedctl/env_loader.sh">: the environment of the
# tradedctl nodes roslaunch starts on this PC over ssh (teleop_two_pcs.launch): the venv and
# the catkin workspace of this checkout (env.sh), then the node's command.
# TRADEDCTL_ROS_IP, when set (e.g. in ~/.bashrc here), becomes ROS_IP: the address the
# other PC reaches this one at.
. "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh" || exit 1
if [ -n "${TRADEDCTL_ROS_IP:-}" ]; then export ROS_IP="$TRADEDCTL_ROS_IP"; fi
exec "$@"
