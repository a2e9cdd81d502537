#!/usr/bin/env bash
# Stable-Baselines3's SAC beside ours on the same work (docs/python.md): sets up (the
# ebe_ac wheel of deploy/python.sh, the full torch of deploy/torch-full.sh with
# stable-baselines3 2.9.2 and the wheel in it), then runs python/bench/sb3_compare.py with
# the arguments given, e.g.
#   deploy/sb3.sh --task pendulum --seeds 4,5,6 --steps 20000
#   deploy/sb3.sh --task pick-and-lift --seeds 4,5,6 --steps 500000
# (`--side ours|sb3`, `--seeds` and `--cpu N` split the runs over processes and cores;
# `--table-only` rewrites the tables and charts of the runs kept in runs/sb3/).
set -euo pipefail
case ${1:-} in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
source "$root/deploy/torch-full.sh"
"$root/deploy/python.sh" > /dev/null
torch_full_venv
if [ ! -f "$full/.sb3-2.9.2" ]; then
  echo "[sb3] installing stable-baselines3 2.9.2 into $full" >&2
  "$full/bin/pip" install --quiet --disable-pip-version-check stable-baselines3==2.9.2 "gymnasium>=1.0,<2"
  touch "$full/.sb3-2.9.2"
fi
"$full/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps "$root"/target/wheels/ebe_ac-*.whl
exec "$full/bin/python" "$root/python/bench/sb3_compare.py" "$@"
