#!/usr/bin/env bash
# Creates (or refreshes) the Python venv `.venv` of the interop and recording tests from
# tests/python/requirements.txt. Idempotent: does nothing when the requirements did not change.
# Exit 0 on success, 1 if the venv could not be built (no network, no python3-venv).
set -uo pipefail
cd "$(dirname "$0")/.."
req=tests/python/requirements.txt
stamp=.venv/.requirements
if [[ -x .venv/bin/python ]] && cmp -s "$req" "$stamp"; then
  exit 0
fi
python3 -m venv .venv || { echo "setup_venv: python3 -m venv failed" >&2; exit 1; }
.venv/bin/python -m pip install -q --disable-pip-version-check -r "$req" \
  || { echo "setup_venv: pip install failed" >&2; exit 1; }
cp "$req" "$stamp"
