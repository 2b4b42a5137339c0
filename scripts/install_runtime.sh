#!/usr/bin/env bash
# The one runtime install step of the cell: the inference service and the executor worker with
# the PyBullet simulation (sim) and UR RTDE (ur) adapters; onnxruntime (the OpenVINO build on x86-64
# Linux), opencv-python-headless, eclipse-zenoh; no torch. The Dockerfile's builder stage and `make venv` both run this script,
# so the image holds what the tests run on (tests/deploy/test_container_files.py checks that).
#
#   PIP="/opt/venv/bin/python -m pip" scripts/install_runtime.sh            # Dockerfile
#   PIP=.venv/bin/pip scripts/install_runtime.sh -q --editable              # make venv
#
# Arguments are passed to `pip install` before the requirement (e.g. --editable, -q).
set -euo pipefail
cd "$(dirname "$0")/.."

# pyproject.toml's extras installed with the base dependencies (none of them may pull torch).
RUNTIME_EXTRAS="sim,ur"

PIP="${PIP:-python -m pip}"
# onnxruntime and onnxruntime-openvino install the same `onnxruntime` module, so exactly one may be
# there: pyproject.toml picks the OpenVINO build on x86-64 Linux (its markers), the plain one
# elsewhere. Where the other build is installed (an older venv), both go first, so the chosen one
# is installed whole rather than over (or under) the other's files.
if [ "$(uname -s)-$(uname -m)" = "Linux-x86_64" ]; then OTHER_ORT=onnxruntime; else OTHER_ORT=onnxruntime-openvino; fi
# shellcheck disable=SC2086  # PIP may be a command with arguments ("python -m pip")
if $PIP show -q "$OTHER_ORT" >/dev/null 2>&1; then
    $PIP uninstall -y -q onnxruntime onnxruntime-openvino
fi
# shellcheck disable=SC2086
$PIP install "$@" ".[${RUNTIME_EXTRAS}]"
