#!/usr/bin/env bash
# The learner's update benchmark side by side with its anchor, in the same run:
# `learner bench-update` (tch, 1 thread, batch 256, Pick-and-Lift shapes) for SAC, EBE-AC
# and DIAYN, and deploy/pytorch_sac_update.py (the same SAC step in PyTorch 2.13.0, eager
# and under torch.compile, as LeanRL compiles CleanRL's; its compile time apart). Each of
# the five runs --repeat times (default 5), interleaved, so that a busy moment hits all
# alike, on one core (taskset, the first the process may use); prints one JSON object: the
# CPU, the median times, the ratios of the medians, and every run.
#
# The reference runs on the full torch wheel (deploy/torch-full.sh).
# Usage: deploy/bench-update.sh [--steps N] [--repeat R]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
source "$root/deploy/bench-args.sh"
bench_args bench-update.sh 1000 "$@"
source "$root/deploy/torch-full.sh"
anchor=$root/deploy/pytorch_sac_update.py

"$root/deploy/bootstrap.sh" >&2
torch_full_venv

learner=${CARGO_TARGET_DIR:-$root/target}/release/learner
core=(taskset -c "$(taskset -pc $$ | sed 's/.*: //; s/[-,].*//')")
runs=()
for _ in $(seq "$repeat"); do
  runs+=("$("${core[@]}" "$learner" bench-update --method sac --steps "$steps" --json)")
  runs+=("$("${core[@]}" "$full/bin/python" "$anchor" --steps "$steps" --threads 1 --json)")
  runs+=("$("${core[@]}" "$full/bin/python" "$anchor" --steps "$steps" --threads 1 --compile --json)")
  runs+=("$("${core[@]}" "$learner" bench-update --method ebe_ac --steps "$steps" --json)")
  runs+=("$("${core[@]}" "$learner" bench-update --method diayn --steps "$steps" --json)")
done
python3 - "${runs[@]}" <<'PY'
import json, statistics, sys
runs = [json.loads(a) for a in sys.argv[1:]]
names = ["ours_sac", "pytorch", "pytorch_compiled", "ours_ebe_ac", "ours_diayn"]
each = {n: runs[i::5] for i, n in enumerate(names)}
us = {n: statistics.median(r["us_per_step"] for r in each[n]) for n in names}
kernels = each["ours_sac"][0]["kernels"]
out = {
    "cpu_model": kernels["cpu_model"],
    "cpu_vendor": kernels["cpu_vendor"],
    "mkl_kernels": kernels["mkl_kernels"],
    "repeat": len(each["ours_sac"]),
    "pytorch_sac_us": us["pytorch"],
    "pytorch_compiled_sac_us": us["pytorch_compiled"],
    "pytorch_compile_s": statistics.median(r["compile_s"] for r in each["pytorch_compiled"]),
    "ours_sac_us": us["ours_sac"],
    "ours_ebe_ac_us": us["ours_ebe_ac"],
    "ours_diayn_us": us["ours_diayn"],
    "ratio_sac_vs_pytorch": us["ours_sac"] / us["pytorch"],
    "speedup_sac_vs_pytorch": us["pytorch"] / us["ours_sac"],
    "speedup_sac_vs_pytorch_compiled": us["pytorch_compiled"] / us["ours_sac"],
    "ratio_ebe_ac_vs_our_sac": us["ours_ebe_ac"] / us["ours_sac"],
    "ratio_diayn_vs_our_sac": us["ours_diayn"] / us["ours_sac"],
    "runs": each,
}
print(json.dumps(out))
PY
