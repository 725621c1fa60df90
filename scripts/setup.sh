#!/usr/bin/env bash
# Set up everything ar601m_grasp needs, from this repository's own files, on Debian 12 with
# Python 3.11: Debian packages, the venv .venv/ with pinned packages, the interface package
# built and installed into the venv, and this package installed into the venv.
# Each step is skipped when its inputs have not changed, so a second run takes a second or two.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=$ROOT/.venv
PY=${PYTHON:-python3.11}

say() { printf '[setup] %s\n' "$*"; }
digest() { cat "$@" | sha256sum | cut -c1-16; }
stamp_ok() { [ -f "$VENV/.stamp-$1" ] && [ "$(cat "$VENV/.stamp-$1")" = "$2" ]; }
stamp_set() { echo "$2" > "$VENV/.stamp-$1"; }

# 1. Debian packages: open3d's import needs libusb; pybullet's renderer needs libgl.
debs=(libusb-1.0-0 libgl1 libgomp1)
missing=()
for deb in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$deb" 2>/dev/null | grep -q 'install ok installed' || missing+=("$deb")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  SUDO=; [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. The venv with pinned Python packages.
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $PY"
  "$PY" -m venv "$VENV"
fi
key=$(digest requirements.txt constraints.txt)
if ! stamp_ok requirements "$key"; then
  say 'installing pinned Python packages (first time: a few minutes)'
  log="$VENV/pip-install.log"
  { "$VENV/bin/python" -m pip install -q --upgrade 'pip==26.3' &&
    "$VENV/bin/python" -m pip install -q -r requirements.txt -c constraints.txt; } >"$log" 2>&1 \
    || { cat "$log"; say "pip install failed (log: $log)"; exit 1; }
  stamp_set requirements "$key"
fi

# 3. The interface package (rosidl, ament_cmake), built and installed into the venv prefix.
key=$(digest $(find interfaces -type f -not -path '*/__pycache__/*' | sort) requirements.txt)
if ! stamp_ok interfaces "$key"; then
  say 'building the interface packages tf2_msgs, control_msgs and ar601m_grasp_interfaces'
  bash interfaces/build.sh "$VENV"
  stamp_set interfaces "$key"
fi

# 4. This package, installed (not editable: editable installs carry no data files, and the
#    share/ and lib/ files are what ament_index_python and ros2 run look for).
key=$(digest $(find ar601m_grasp urdf config nodes launch resource -type f \
  -not -path '*/__pycache__/*' | sort) setup.py setup.cfg package.xml)
if ! stamp_ok package "$key"; then
  say 'installing ar601m_grasp into the venv'
  "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation . >/dev/null
  rm -rf build/lib build/bdist* ar601m_grasp.egg-info
  stamp_set package "$key"
fi
say "ready: $VENV"
