#!/usr/bin/env bash
# What choosing MKL's kernels by CPU features (every binary's default,
# learning/src/kernels.rs) does to the learner's speed, in one run: `learner bench-update`
# in the learnable profile's shapes (128 x 128 networks, batch 256, 1 thread) for SAC and
# EBE-AC, with MKL's own vendor check (EBE_MKL_DISPATCH=vendor, the anchor) and by default,
# each --repeat times (default 5), interleaved, so that a busy moment hits all alike;
# prints one JSON object: the median times, their ratios and every run. On an Intel CPU
# the ratios are ~1 (the vendor check says Intel there either way).
# Usage: deploy/bench-mkl-vendor.sh [--steps N] [--repeat R]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
source "$root/deploy/bench-args.sh"
bench_args bench-mkl-vendor.sh 300 "$@"

"$root/deploy/bootstrap.sh" >&2
cd "$root"
bench() { # config [env...]
  local config=$1; shift
  env "$@" "${CARGO_TARGET_DIR:-$root/target}/release/learner" bench-update --config "$config" --steps "$steps" --json
}
runs=()
for _ in $(seq "$repeat"); do
  for method in sac ebe_ac; do
    config=configs/learnable/pick-and-lift/$method.toml
    runs+=("$(bench "$config" EBE_MKL_DISPATCH=vendor)")
    runs+=("$(bench "$config")")
  done
done
python3 - "${runs[@]}" <<'PY'
import json, statistics, sys
runs = [json.loads(a) for a in sys.argv[1:]]
names = ["sac_vendor", "sac_features", "ebe_ac_vendor", "ebe_ac_features"]
each = {n: runs[i::4] for i, n in enumerate(names)}
us = {n: statistics.median(r["us_per_step"] for r in each[n]) for n in names}
out = {
    "cpu_vendor": runs[0]["kernels"]["cpu_vendor"],
    "cpu_model": runs[0]["kernels"]["cpu_model"],
    "repeat": len(each["sac_vendor"]),
    **{f"{n}_us": us[n] for n in names},
    "speedup_sac": us["sac_vendor"] / us["sac_features"],
    "speedup_ebe_ac": us["ebe_ac_vendor"] / us["ebe_ac_features"],
    "runs": each,
}
print(json.dumps(out))
PY
