#!/usr/bin/env bash
# The project's test command (README): builds every binary, runs every test of the workspace
# (the end-to-end tests that start the real processes over DDS included), then the Python
# tests that talk to a run as real ROS 2 Jazzy nodes (rclpy) and read its recordings, then checks
# every run's verdicts with an independent checker.
# The DDS tests run their processes in private network namespaces (`unshare -n`): run as root.
set -euo pipefail
cd "$(dirname "$0")/.."
# With DDS Security (docs/security.md; needs libssl-dev and pkg-config), so that
# tests/tests/security.rs runs the nodes secure. Build and test use the same feature set, so the
# test step rebuilds nothing.
features=(--features ros_shell/security)
# Every run folder the tests make is registered here (tests/src/lib.rs, tests/python/conftest.py)
# and checked at the end by the independent checker (docs/checker.md).
export FORMATION_CHECK_RUNS="$PWD/target/check-runs"
rm -rf "$FORMATION_CHECK_RUNS" && mkdir -p "$FORMATION_CHECK_RUNS"
cargo build --release --workspace --all-targets "${features[@]}"
cargo test --release --workspace "${features[@]}"
# The vendored RustDDS (a [patch.crates-io] source, not a workspace member): the unit tests of
# its `formation patch` changes (docs/upstream/), built apart in target/vendor-rustdds, with
# DDS Security as the nodes are (one of them is a Discovery part built only with it).
CARGO_TARGET_DIR=target/vendor-rustdds cargo test --release --locked \
  --manifest-path vendor/rustdds/Cargo.toml --features security --lib -- formation_patch

if ! compgen -G "tests/python/test_*.py" >/dev/null; then
  echo "tests/run.sh: no Python tests in tests/python"
elif tests/setup_venv.sh; then
  .venv/bin/python -m pytest -q -rA tests/python
elif [[ "${CI:-}" == "true" ]]; then
  echo "tests/run.sh: the Python venv could not be built, and CI must run the Python tests" >&2
  exit 1
else
  echo "SKIPPED: the Python tests (rclpy interop, MCAP read-back): the venv could not be built" >&2
fi

# The independent checker: every registered run's margins, final errors and verdicts recomputed
# from its trajectory.csv and compared with its summary.json (docs/checker.md).
if tests/setup_venv.sh; then
  .venv/bin/python tests/checker/check_run.py --quiet --registry "$FORMATION_CHECK_RUNS/runs.txt"
elif [[ "${CI:-}" == "true" ]]; then
  echo "tests/run.sh: the Python venv could not be built, and CI must run the run checker" >&2
  exit 1
else
  echo "SKIPPED: the run checker (tests/checker/check_run.py): the venv could not be built" >&2
fi
