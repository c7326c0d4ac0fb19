#!/usr/bin/env bash
# Mutation checks: plants one small error at a time in a copy of the repository and shows that
# the tests catch each one (docs/testing.md). Not part of tests/run.sh: each
# mutant rebuilds the core crate and its tests (a few minutes on 2 cores).
#
#   tests/mutation.sh            # every mutant
#   tests/mutation.sh barrier    # the mutants whose name contains "barrier"
#
# For each mutant: copy the working tree (without target/ and .venv/) to a scratch folder,
# apply the one-line change (the script fails if the line is not found: a mutant that changes
# nothing would prove nothing), run the tests of the layer where the planted error lives, and
# expect them to FAIL. The unmutated copy runs first and must pass. Exit 0 when every mutant
# was caught, 1 when one survived or the baseline failed.
set -uo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
work=${MUTATION_DIR:-$root/target/mutation}
filter=${1:-}
export CARGO_TARGET_DIR=$work/target
mkdir -p "$work"

# name | file | perl substitution (applied once) | test command (run in the copy)
mutants=(
  "barrier-derivative|core/src/potential.rs|s/\(t \* \(3\.0 - t \* \(3\.0 - t\)\), 3\.0 \* u \* u \/ c\)/(t * (3.0 - t * (3.0 - t)), 3.03 * u * u \/ c)/|cargo test --release -q -p formation_core --lib potential"
  "control-torque-sign|core/src/control.rs|s/let torque = -\(inv\.transpose\(\)/let torque = (inv.transpose()/|cargo test --release -q -p formation_core"
  "monitor-obstacle-margin|core/src/monitor.rs|s/\(st\.position\(\) - o\.center\)\.norm\(\) - \(s\.agents\[i\]\.radius \+ o\.radius\)/(st.position() - o.center).norm() - (s.agents[i].radius + 0.99 * o.radius)/|cargo test --release -q -p formation_core"
)

copy() {
  rm -rf "$work/src"
  mkdir -p "$work/src"
  tar -C "$root" --exclude=./target --exclude=./.venv --exclude=./out -cf - . | tar -C "$work/src" -xf -
}

echo "mutation: baseline (no mutant) must pass"
copy
if ! (cd "$work/src" && cargo test --release -q -p formation_core >"$work/baseline.log" 2>&1); then
  echo "mutation: the unmutated tests fail; see $work/baseline.log" >&2
  exit 1
fi
echo "mutation: baseline passed"

survived=0
for m in "${mutants[@]}"; do
  IFS='|' read -r name file subst cmd <<<"$m"
  [[ -n "$filter" && "$name" != *"$filter"* ]] && continue
  copy
  before=$(sha256sum "$work/src/$file")
  perl -0pi -e "$subst" "$work/src/$file"
  if [[ "$(sha256sum "$work/src/$file")" == "$before" ]]; then
    echo "mutation: $name: the line to change was not found in $file (update this script)" >&2
    exit 1
  fi
  log=$work/$name.log
  if (cd "$work/src" && eval "$cmd" >"$log" 2>&1); then
    echo "SURVIVED $name ($file): \`$cmd\` passed with the planted error; see $log"
    survived=1
  else
    failed=$(grep -E '^test .* FAILED$|^    [a-z0-9_:]+$' "$log" | sed -E 's/^test (.*) \.\.\. FAILED$/\1/; s/^ +//' | sort -u | tr '\n' ' ')
    echo "caught   $name ($file): failing tests: ${failed:-see $log}"
  fi
done
exit $survived
