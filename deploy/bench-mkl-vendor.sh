#!/usr/bin/env bash
# What target/mkl-any-vendor.so (deploy/mkl-any-vendor.c) does to the learner's speed, in
# one run: `learner bench-update` in the learnable profile's shapes (128 x 128 networks,
# batch 256, 1 thread) for SAC and EBE-AC, with MKL's own kernel choice (the anchor) and
# with the library loaded, each --repeat times (default 5), interleaved, so that a busy
# moment hits all alike; prints one JSON object: the median times, their ratios and every
# run. On an Intel CPU the ratios are ~1 (the library changes nothing there).
# Usage: deploy/bench-mkl-vendor.sh [--steps N] [--repeat R]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
source "$root/deploy/bench-args.sh"
bench_args bench-mkl-vendor.sh 300 "$@"

"$root/deploy/bootstrap.sh" >&2
cd "$root"
bench() { # config [env...]
  local config=$1; shift
  env "$@" target/release/learner bench-update --config "$config" --steps "$steps" --json
}
runs=()
for _ in $(seq "$repeat"); do
  for method in sac ebe_ac; do
    config=configs/learnable/pick-and-lift/$method.toml
    runs+=("$(bench "$config")")
    runs+=("$(bench "$config" LD_PRELOAD="$root/target/mkl-any-vendor.so")")
  done
done
python3 - "$(grep -m 1 '^vendor_id' /proc/cpuinfo | sed 's/.*: //')" "${runs[@]}" <<'PY'
import json, statistics, sys
vendor, runs = sys.argv[1], [json.loads(a) for a in sys.argv[2:]]
names = ["sac_vendor", "sac_features", "ebe_ac_vendor", "ebe_ac_features"]
each = {n: runs[i::4] for i, n in enumerate(names)}
us = {n: statistics.median(r["us_per_step"] for r in each[n]) for n in names}
out = {
    "cpu_vendor": vendor,
    "repeat": len(each["sac_vendor"]),
    **{f"{n}_us": us[n] for n in names},
    "speedup_sac": us["sac_vendor"] / us["sac_features"],
    "speedup_ebe_ac": us["ebe_ac_vendor"] / us["ebe_ac_features"],
    "runs": each,
}
print(json.dumps(out))
PY
