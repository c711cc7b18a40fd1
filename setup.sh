#!/usr/bin/env bash
# Sets up everything tradedctl needs on a fresh Debian 12 machine (as root):
#   1. Debian's ROS 1 packages (apt)       2. the pinned Python venv (.venv)
#   3. a catkin workspace (.ws) that links to this repo, built with the venv's python.
# Re-running it is fast: each step is skipped when its inputs did not change.
# On any failure it says which step failed and exits non-zero; the stamp that
# marks a step as done is only written after that step succeeded.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
WS="$ROOT/.ws"
STAMPS="$VENV/.tradedctl-stamps"
log() { echo "[setup] $*"; }
fail() { echo "[setup] FAILED: $*" >&2; exit 1; }

APT_PACKAGES=(catkin python3-rospy python3-roslaunch python3-rostest python3-rosbag
  python3-rosservice python3-rostopic python3-rosnode python3-rosparam python3-rosmaster
  rosout rosbash python3-genpy ros-message-generation ros-message-runtime librostest-dev
  ros-std-msgs libstd-msgs-dev python3-std-msgs ros-std-srvs libstd-srvs-dev python3-std-srvs
  ros-sensor-msgs libsensor-msgs-dev python3-sensor-msgs
  ros-geometry-msgs libgeometry-msgs-dev python3-geometry-msgs
  ros-trajectory-msgs libtrajectory-msgs-dev python3-trajectory-msgs
  ros-visualization-msgs libvisualization-msgs-dev python3-visualization-msgs
  python3-tf2-ros python3-tf2-geometry-msgs python3-tf2-msgs ros-tf2-msgs
  python3-actionlib python3-actionlib-msgs ros-actionlib-msgs libactionlib-msgs-dev
  python3-rosgraph python3-rosgraph-msgs python3-venv python3-dev cmake g++
  python3-diagnostic-updater python3-diagnostic-msgs ros-diagnostic-msgs   # /diagnostics from every node
  libusb-1.0-0 libgomp1
  liblapack3 libglut3.12 libglu1-mesa libxrandr2 libfreetype6)   # robotic (KOMO, planning benchmark only)

# 1. apt -----------------------------------------------------------------
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "apt: installing ${#missing[@]} packages: ${missing[*]}"
  [ "$(id -u)" = 0 ] || fail "apt step: run as root (or install: ${missing[*]})"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq || fail "apt step: apt-get update"
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
    || fail "apt step: apt-get install ${missing[*]}"
else
  log "apt: all ROS 1 packages present"
fi

# 2. venv ----------------------------------------------------------------
req_hash=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -x "$VENV/bin/python" ]; then
  log "venv: creating $VENV from /usr/bin/python3 (--system-site-packages)"
  /usr/bin/python3 -m venv --system-site-packages "$VENV" || fail "venv step: python3 -m venv"
fi
if [ "$(cat "$STAMPS/requirements" 2>/dev/null)" != "$req_hash" ]; then
  log "venv: pip install -r requirements.txt (torch is large: a few minutes the first time)"
  rm -f "$STAMPS/requirements"
  { "$VENV/bin/pip" install --disable-pip-version-check -q -r requirements.txt 2>&1; } \
    | { grep -v "is ignored: it is neither a file nor a directory" || true; } \
    || fail "pip step: pip install -r requirements.txt (see the pip error above)"
  "$VENV/bin/python" -c "import rospy, torch, torchvision, pybullet, fcl, open3d, trimesh, toppra, osqp, rosbags, pycpd" \
    || fail "pip step: the venv cannot import its packages together with rospy"
  mkdir -p "$STAMPS" && echo "$req_hash" > "$STAMPS/requirements"
else
  log "venv: requirements unchanged"
fi

# 3. catkin workspace ------------------------------------------------------
mkdir -p "$WS/src"
exec 9>"$WS/.build.lock"; flock 9   # one build at a time (parallel shells, tests)
# The package in the workspace is a folder of links to the repo's top-level
# entries (not one link to the repo, which holds .ws itself: rospack/rosrun
# would walk into the workspace again and find every node twice).
PKG="$WS/src/tradedctl"
[ -L "$PKG" ] && rm -f "$PKG"
mkdir -p "$PKG"
for e in "$ROOT"/*; do ln -sfn "$e" "$PKG/$(basename "$e")"; done
find "$PKG" -maxdepth 1 -xtype l -delete   # entries removed from the repo
build_hash=$(cat package.xml CMakeLists.txt setup.py msg/*.msg srv/*.srv action/*.action | sha256sum | cut -d' ' -f1)
nodes_hash=$(ls scripts test "$ROOT" | sha256sum | cut -d' ' -f1)
if [ "$(cat "$STAMPS/build" 2>/dev/null)" != "$build_hash-$nodes_hash" ] || [ ! -f "$WS/devel/setup.bash" ]; then
  log "catkin: building the workspace $WS"
  rm -f "$STAMPS/build"
  ( cd "$WS" && \
    catkin_make --force-cmake -DPYTHON_EXECUTABLE="$VENV/bin/python" -DCATKIN_ENABLE_TESTING=ON > "$WS/build.log" 2>&1 ) \
    || { tail -30 "$WS/build.log" >&2; fail "catkin step: catkin_make (log: $WS/build.log)"; }
  mkdir -p "$STAMPS" && echo "$build_hash-$nodes_hash" > "$STAMPS/build"
else
  log "catkin: workspace up to date"
fi
log "done: source env.sh to use it"
