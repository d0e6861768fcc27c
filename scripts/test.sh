#!/usr/bin/env bash
# The whole test suite on a fresh Debian 12 machine: installs what it needs from the package
# registries (Vulkan for SAPIEN from bookworm-backports when run as root; the package with its
# test, ManiSkill and MJX extras, which builds the Rust extension), then runs rustfmt, clippy and
# ruff, the Rust tests, the stub check, mypy and pytest (where a skipped test fails the run unless
# it needs mani-skill or mjx, tests/python/conftest.py). Run from anywhere; exits non-zero on the
# first failure.
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ "$(id -u)" -eq 0 ]]; then
    bash .ci/install-system.sh
fi
python3 -m pip install --quiet --editable ".[test,maniskill,mjx]"
if command -v rustup >/dev/null; then
    rustup component add rustfmt clippy
fi

cargo fmt --check
cargo clippy --all-targets -- -D warnings
cargo clippy --features python -- -D warnings
python3 -m ruff check .
cargo test --release
python3 -m mypy.stubtest video2stl._core
python3 -m mypy
python3 -m pytest -q
