#!/usr/bin/env bash
# Build the interface package ar601m_grasp_interfaces with the venv's cmake and install it
# into the venv prefix, where rclpy (from the PyPI ROS wheels) and ament_index find it with
# no environment variables at run time.
#   usage: bash interfaces/build.sh <venv_prefix>
# Build folder: <repo>/build/interfaces. Quiet on success; on failure prints the log and
# exits non-zero. Safe to run again: an unchanged package rebuilds and reinstalls nothing.
# (In a ROS 2 workspace, build it with colcon instead: colcon build --paths <repo>/interfaces)
set -euo pipefail

if [ $# -ne 1 ]; then
  echo 'usage: bash interfaces/build.sh <venv_prefix>' >&2
  exit 2
fi
SRC_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(dirname "$SRC_DIR")
PREFIX=$(cd "$1" && pwd)
BUILD_DIR=$ROOT/build/interfaces
LOG=$BUILD_DIR/build.log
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

mkdir -p "$BUILD_DIR"
: > "$LOG"
run() {
  echo "+ $*" >> "$LOG"
  if ! "$@" >> "$LOG" 2>&1; then
    echo "build.sh: failed: $*" >&2
    cat "$LOG" >&2
    exit 1
  fi
}
run "$CMAKE" -S "$SRC_DIR" -B "$BUILD_DIR" \
  -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$PREFIX" \
  -DPython3_EXECUTABLE="$PYTHON" \
  -DBUILD_TESTING=OFF
run "$CMAKE" --build "$BUILD_DIR" -j "$JOBS"
run "$CMAKE" --install "$BUILD_DIR"
