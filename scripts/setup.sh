#!/usr/bin/env bash
# Installs what fipp needs on a fresh Debian machine: Debian's libusb-1.0-0
# (``import open3d`` fails without it), a virtual environment, and the package
# with its test extras. Safe to run again.
set -euo pipefail
venv=${1:-.venv}

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = "0" ]; then
        echo "setup: installing Debian's libusb-1.0-0 (needed by open3d)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "setup: open3d needs libusb-1.0-0; run: sudo apt-get install -y libusb-1.0-0" >&2
        exit 2
    fi
fi

if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -e '.[test]'
"$venv/bin/python" -c 'import open3d, rosbags, mcap' >/dev/null
echo "setup: ready ($venv)"
