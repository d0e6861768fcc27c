#!/usr/bin/env bash
# The whole test suite on a fresh Debian 12 machine: installs what it needs from the package
# registries (Vulkan for SAPIEN from bookworm-backports when run as root; the package with its
# test, ManiSkill and MJX extras, which builds the Rust extension), then runs the Rust tests, the
# stub check, mypy and pytest. Run from anywhere; exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ "$(id -u)" -eq 0 ]]; then
    bash .ci/install-system.sh
fi
python3 -m pip install --quiet --editable ".[test,maniskill,mjx]"

cargo test --release
python3 -m mypy.stubtest video2stl._core
python3 -m mypy
python3 -m pytest -q
