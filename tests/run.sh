#!/usr/bin/env bash
# The project's test command (README): builds every binary, then runs every test of the
# workspace, the end-to-end tests that start the real processes over DDS included.
# The DDS tests run their processes in private network namespaces (`unshare -n`): run as root.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --all-targets
cargo test --release --workspace
