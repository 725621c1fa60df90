#!/usr/bin/env bash
# Build the interface packages with the venv's cmake and install them into the venv prefix,
# where rclpy (from the PyPI ROS wheels) and ament_index find them with no environment
# variables at run time: tf2_msgs (upstream's TFMessage) and control_msgs (upstream's
# FollowJointTrajectory), both under upstream/ (the wheels have neither), and
# ar601m_grasp_interfaces.
#   usage: bash interfaces/build.sh <venv_prefix>
# Build folders: <repo>/build/interfaces/<package>. Quiet on success; on failure prints the log and
# exits non-zero. Safe to run again: an unchanged package rebuilds and reinstalls nothing.
# (In a ROS 2 workspace, build ours with colcon instead: colcon build --paths <repo>/interfaces;
# there tf2_msgs and control_msgs come with ROS, e.g. apt's ros-<distro>-tf2-msgs and
# ros-<distro>-control-msgs.)
set -euo pipefail

if [ $# -ne 1 ]; then
  echo 'usage: bash interfaces/build.sh <venv_prefix>' >&2
  exit 2
fi
SRC_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(dirname "$SRC_DIR")
PREFIX=$(cd "$1" && pwd)
BUILD_ROOT=$ROOT/build/interfaces
CMAKE=$PREFIX/bin/cmake
PYTHON=$PREFIX/bin/python
JOBS=2

for tool in "$CMAKE" "$PYTHON"; do
  if [ ! -x "$tool" ]; then
    echo "build.sh: $tool not found: is $PREFIX a venv with the cmake and ROS wheels?" >&2
    exit 1
  fi
done

# Only the venv: a sourced ROS install must not mix its packages (or its Python's) in.
export AMENT_PREFIX_PATH=$PREFIX
export CMAKE_PREFIX_PATH=$PREFIX
unset PYTHONPATH

build() {  # build <source folder> <package name>
  local src=$1 build_dir=$BUILD_ROOT/$2 listing
  LOG=$build_dir/build.log
  # A removed interface leaves its generated sources behind in an incremental build (the type
  # support library then needs symbols of a type that is gone): build anew when the set of
  # interface files changed (or is not known: a build folder from before this check).
  listing=$(cd "$src" && find . -name '*.msg' -o -name '*.srv' -o -name '*.action' | sort)
  if [ -d "$build_dir" ] && [ "$(cat "$build_dir/interfaces.list" 2>/dev/null)" != "$listing" ]
  then
    rm -rf "$build_dir"
  fi
  mkdir -p "$build_dir"
  : > "$LOG"
  run "$CMAKE" -S "$src" -B "$build_dir" \
    -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$PREFIX" \
    -DPython3_EXECUTABLE="$PYTHON" \
    -DBUILD_TESTING=OFF
  run "$CMAKE" --build "$build_dir" -j "$JOBS"
  run "$CMAKE" --install "$build_dir"
  echo "$listing" > "$build_dir/interfaces.list"
}
run() {
  echo "+ $*" >> "$LOG"
  if ! "$@" >> "$LOG" 2>&1; then
    echo "build.sh: failed: $*" >&2
    cat "$LOG" >&2
    exit 1
  fi
}
build "$SRC_DIR/upstream/tf2_msgs" tf2_msgs
build "$SRC_DIR/upstream/control_msgs" control_msgs
build "$SRC_DIR" ar601m_grasp_interfaces
