#!/usr/bin/env bash
# The learner's update benchmark side by side with its anchor, in the same run:
# `learner bench-update` (tch, 1 thread, batch 256, Pick-and-Lift shapes) for SAC, EBE-AC
# and DIAYN, and deploy/pytorch_sac_update.py (PyTorch eager, same shapes, same
# torch 2.13.0). Prints one JSON object: times and the ratios ours / PyTorch.
#
# The reference needs the full torch wheel (its Python package imports cuDNN and the rest),
# so a second venv is created under $EBE_CACHE on first use (~4.7 GB, ~2 min).
# Usage: deploy/bench-update.sh [--steps N]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
steps=1000
[[ ${1:-} == --steps ]] && steps=${2:?--steps needs a number}
cache=${EBE_CACHE:-$HOME/.cache/ebe-ac}
full=$cache/torch-full-2.13.0
anchor=$root/deploy/pytorch_sac_update.py

"$root/deploy/bootstrap.sh" >&2
if [ ! -f "$full/.complete" ]; then
  echo "[bench] installing the full torch==2.13.0 for the PyTorch anchor into $full" >&2
  rm -rf "$full"
  python3 -m venv "$full"
  "$full/bin/pip" install --quiet --disable-pip-version-check torch==2.13.0
  touch "$full/.complete"
fi

learner=$root/target/release/learner
ours_sac=$("$learner" bench-update --method sac --steps "$steps" --json)
pytorch=$("$full/bin/python" "$anchor" --steps "$steps" --threads 1 --json)
ours_ebe=$("$learner" bench-update --method ebe_ac --steps "$steps" --json)
ours_diayn=$("$learner" bench-update --method diayn --steps "$steps" --json)
python3 - "$ours_sac" "$pytorch" "$ours_ebe" "$ours_diayn" <<'PY'
import json, sys
sac, pt, ebe, diayn = (json.loads(a) for a in sys.argv[1:])
out = {
    "pytorch_sac_us": pt["us_per_step"],
    "ours_sac_us": sac["us_per_step"],
    "ours_ebe_ac_us": ebe["us_per_step"],
    "ours_diayn_us": diayn["us_per_step"],
    "ratio_sac_vs_pytorch": sac["us_per_step"] / pt["us_per_step"],
    "speedup_sac_vs_pytorch": pt["us_per_step"] / sac["us_per_step"],
    "ratio_ebe_ac_vs_our_sac": ebe["us_per_step"] / sac["us_per_step"],
    "ratio_diayn_vs_our_sac": diayn["us_per_step"] / sac["us_per_step"],
    "runs": {"ours_sac": sac, "pytorch": pt, "ours_ebe_ac": ebe, "ours_diayn": diayn},
}
print(json.dumps(out))
PY
