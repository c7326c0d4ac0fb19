# Sourced by the other scripts: finds the built binaries.
# FORMATION_BIN_DIR overrides; else target/release of this checkout.
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
BIN_DIR="${FORMATION_BIN_DIR:-$here/../target/release}"
for b in world_node agent_node; do
  if [ ! -x "$BIN_DIR/$b" ]; then
    echo "error: $BIN_DIR/$b not found: build with 'cargo build --release' (or set FORMATION_BIN_DIR)" >&2
    exit 2
  fi
done
# ROS_DOMAIN_ID selects the DDS domain (default 0); every process of one run needs the same.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
