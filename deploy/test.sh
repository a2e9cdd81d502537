#!/usr/bin/env bash
# Set up the machine (deploy/bootstrap.sh, deploy/python.sh), then check formatting,
# import circles and feature unification and run every test of the workspace in release
# and the Python package's. Extra arguments go to `cargo test` (e.g. a test name filter).
set -euo pipefail
if [[ ${1:-} == -h || ${1:-} == --help ]]; then
  sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"
  exit 0
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/deploy/bootstrap.sh"
# The Python package's venv (deploy/python.sh): actor/tests/python.rs plays Python
# rollouts against the Rust env, and python/tests/test_envs.py runs below.
EBE_PYTHON=$("$root/deploy/python.sh" | tail -n 1)
export EBE_PYTHON
cd "$root"
cargo fmt --all -- --check
# No import circles between files (between files, not only crates): from the `use` lines.
python3 deploy/import-circles.py
# Building one crate and the workspace do not rebuild each other's dependencies.
python3 deploy/feature-unification.py
cargo test --release --workspace --locked "$@"
if [ $# -eq 0 ]; then
  # The Gymnasium environments: check_env, the expert through Python, Pendulum-v1.
  "$EBE_PYTHON" python/tests/test_envs.py
fi
if [ $# -eq 0 ]; then
  # With MKL's own vendor check (its other kernels on a CPU not Intel's; the default picks
  # them by CPU features, learning/src/kernels.rs): the fast path still matches the
  # reference, and runs are still deterministic.
  EBE_MKL_DISPATCH=vendor cargo test --release --workspace --locked --test gradients
  EBE_MKL_DISPATCH=vendor cargo test --release --workspace --locked \
    --test learning checkpoints_restore_the_learner_and_runs_are_deterministic
fi
