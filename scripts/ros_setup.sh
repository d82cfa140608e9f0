#!/usr/bin/env bash
# Set up the ROS 1 pieces of the real-robot path (sherlearn.robot.ros), idempotently, on Debian:
#   1. Debian's ROS 1 packages (roscore, rospy and the message packages), apt-get, if missing;
#   2. rospy's pure-Python dependencies from PyPI into .venv (rospkg catkin-pkg pyyaml netifaces);
#   3. a folder .venv/ros1 holding links to only the ROS packages of Debian's dist-packages, and a
#      .pth in .venv that puts it on sys.path (DESIGN.md section 7: pointing a .pth at all of
#      Debian's dist-packages breaks on its 3.11-compiled modules).
# Quick when already done (no apt, no pip): safe to run on every CI run. scripts/setup.sh calls it.
# Set SHERLEARN_SKIP_ROS=1 to skip it (sherlearn works without ROS; the ROS tests then skip).
set -euo pipefail
cd "$(dirname "$0")/.."
[ "${SHERLEARN_SKIP_ROS:-0}" = "1" ] && exit 0
PY=.venv/bin/python
[ -x "$PY" ] || { echo "ros_setup.sh: run scripts/setup.sh first (no .venv)" >&2; exit 1; }

APT_PKGS="ros-core python3-rospy python3-geometry-msgs python3-std-msgs python3-sensor-msgs"
ROS_MODULES="rospy rosgraph genpy genmsg roslib catkin rosgraph_msgs roscpp std_msgs geometry_msgs sensor_msgs"
DIST=/usr/lib/python3/dist-packages

if ! command -v roscore >/dev/null 2>&1 || [ ! -d "$DIST/rospy" ] || [ ! -d "$DIST/sensor_msgs" ]; then
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "ros_setup.sh: no apt-get here; install ROS 1 (ros-core, rospy) by hand or set SHERLEARN_SKIP_ROS=1" >&2
    exit 1
  fi
  . scripts/apt_install.sh
  # shellcheck disable=SC2086
  apt_install $APT_PKGS
fi

if ! "$PY" -c 'import rospkg, catkin_pkg, yaml, netifaces' >/dev/null 2>&1; then
  "$PY" -m pip install -q rospkg catkin-pkg pyyaml netifaces
fi

LINKS=.venv/ros1
mkdir -p "$LINKS"
for mod in $ROS_MODULES; do
  if [ -e "$DIST/$mod" ] && [ ! -e "$LINKS/$mod" ]; then
    ln -sfn "$DIST/$mod" "$LINKS/$mod"
  fi
done
SITE=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
PTH="$SITE/sherlearn_ros1.pth"
WANT="$(cd "$LINKS" && pwd)"
if [ ! -f "$PTH" ] || [ "$(cat "$PTH")" != "$WANT" ]; then
  echo "$WANT" > "$PTH"
fi
if ! "$PY" -c 'import rospy, std_msgs.msg, geometry_msgs.msg, sensor_msgs.msg' >/dev/null 2>&1; then
  echo "ros_setup.sh: rospy still does not import from $PY; see DESIGN.md section 7" >&2
  exit 1
fi
