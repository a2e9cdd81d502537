#!/usr/bin/env bash
# Set up the machine (deploy/bootstrap.sh), then check formatting and import circles and
# run every test of the workspace in release. Extra arguments go to `cargo test` (e.g. a test name filter).
set -euo pipefail
if [[ ${1:-} == -h || ${1:-} == --help ]]; then
  sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"
  exit 0
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/deploy/bootstrap.sh"
cd "$root"
cargo fmt --all -- --check
# No import circles between files (between files, not only crates): from the `use` lines.
python3 deploy/import-circles.py
# Building one crate and the workspace do not rebuild each other's dependencies.
python3 deploy/feature-unification.py
cargo test --release --workspace --locked "$@"
if [ $# -eq 0 ]; then
  # With MKL's own vendor check (its other kernels on a CPU not Intel's; the default picks
  # them by CPU features, learning/src/kernels.rs): the fast path still matches the
  # reference, and runs are still deterministic.
  EBE_MKL_DISPATCH=vendor cargo test --release --workspace --locked --test gradients
  EBE_MKL_DISPATCH=vendor cargo test --release --workspace --locked \
    --test learning checkpoints_restore_the_learner_and_runs_are_deterministic
fi
