#!/bin/sh
# Python packages the interop tests need (tests/can_interop_python.rs,
# tests/canopen_interop.rs): python-can with its slcan interface, pyserial for
# socket:// URLs, python canopen as the independent CANopen node, and mcap for
# reading the console's recordings, pinned in tests/interop/requirements.txt;
# idempotent (pip skips what is already installed at that version). The tests
# need no such step: without the packages they set up their own venv under
# target/ (tests/interop/python.rs).
#
# Usage: .ci/interop-deps.sh            (uses $PKMCTL_PYTHON, else python3)
set -eu
export PIP_ROOT_USER_ACTION=ignore  # CI runs as root in a throwaway container
PYTHON="${PKMCTL_PYTHON:-python3}"
"$PYTHON" -m pip install --quiet --disable-pip-version-check \
    -r "$(dirname "$0")/../tests/interop/requirements.txt"
"$PYTHON" -c 'import can, canopen, serial, mcap; print("interop deps:", "python-can", can.__version__, "canopen", canopen.__version__, "pyserial", serial.__version__)'
