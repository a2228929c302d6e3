#!/usr/bin/env bash
# Set up mpeg4face on a fresh Debian/Ubuntu machine: system packages, .venv, pip install.
#   bash scripts/setup.sh         runtime only
#   bash scripts/setup.sh --dev   with the test and lint tools
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/install-system-deps.sh

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
if [ "${1:-}" = "--dev" ]; then
  .venv/bin/python -m pip install --quiet -e ".[dev]"
else
  .venv/bin/python -m pip install --quiet -e .
fi
.venv/bin/mpeg4face --version
