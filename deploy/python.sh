#!/usr/bin/env bash
# The Python package (python/: the tasks as Gymnasium environments, docs/python.md): sets
# up (deploy/bootstrap.sh), builds the `ebe_ac` wheel with maturin into a venv cached under
# $EBE_CACHE (default ~/.cache/ebe-ac, beside the libtorch venv) with gymnasium and numpy,
# and prints that venv's python as its last line:
#   py=$(deploy/python.sh | tail -n 1); $py -c 'import gymnasium, ebe_ac; gymnasium.make("ebe_ac/PickAndLift-v0")'
# Idempotent: a second call rebuilds the wheel incrementally and reinstalls it.
set -euo pipefail
case ${1:-} in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=${EBE_CACHE:-$HOME/.cache/ebe-ac}/python
log() { printf '[python] %s\n' "$*" >&2; }
"$root/deploy/bootstrap.sh" >&2
if [ ! -f "$venv/.complete" ]; then
  log "making $venv (maturin, gymnasium, numpy)"
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.5,<2" "gymnasium>=1.0,<2" "numpy>=1.23"
  touch "$venv/.complete"
fi
log "building the ebe_ac wheel"
rm -rf "$root/target/wheels"
(cd "$root/python" && "$venv/bin/maturin" build --release --locked --quiet -i "$venv/bin/python" -o "$root/target/wheels" >&2)
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps "$root"/target/wheels/ebe_ac-*.whl
echo "$venv/bin/python"
