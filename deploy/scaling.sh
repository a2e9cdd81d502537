#!/usr/bin/env bash
# Throughput study: env steps/s, learner steps/s, achieved gradient steps per episode,
# policy lag and env steps played for N = 1, 2, 4 actors in sync mode, async mode at the
# same ratio, and async mode at samples_per_insert = 64 (about half of it), each a real
# run through deploy/local.sh. Writes docs/scaling.csv, docs/scaling.md (a table) and
# docs/scaling.png.
#
# Usage: deploy/scaling.sh [--config FILE] [--steps ENV_STEPS]   (defaults: Pick-and-Lift
# EBE-AC, 6000 env steps per run)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
config=$root/configs/pick-and-lift/ebe_ac.toml
steps=6000
while [[ $# -gt 0 ]]; do
  case $1 in
    --config) config=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    *) echo "deploy/scaling.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
csv=$root/docs/scaling.csv
echo "mode,samples_per_insert,actors,env_steps,played,episodes,wall_s,env_steps_per_s,learner_steps_per_s,gradient_steps_per_episode,mean_policy_lag,max_policy_lag,replay_inserted" > "$csv"
for variant in sync:0 async:0 async:64; do
  mode=${variant%:*} spi=${variant#*:}
  for n in 1 2 4; do
    out=$("$root/deploy/local.sh" "$n" --config "$config" --set "train.total_env_steps=$steps" \
      --set "runtime.mode=\"$mode\"" --set "runtime.samples_per_insert=$spi" \
      --set "train.eval_every=0" --set "train.eval_episodes=0" 2> /dev/null | tail -n 1)
    dir=${out#results in }
    python3 - "$dir" "$mode" "$spi" "$n" >> "$csv" <<'PY'
import glob, json, sys
d, mode, spi, n = sys.argv[1:]
l = json.load(open(f"{d}/counters/learner.json"))
r = json.load(open(f"{d}/counters/replay.json"))
played = sum(json.load(open(f))["env_steps"] for f in glob.glob(f"{d}/counters/actor-*.json"))
w = l["wall_seconds"]
mode = mode if spi == "0" else f"{mode} spi={spi}"  # one chart line per variant
print(f'{mode},{spi},{n},{l["env_steps"]},{played},{l["episodes"]},{w:.1f},{l["env_steps"]/w:.0f},{l["learner_steps"]/w:.0f},'
      f'{l["gradient_steps_per_episode"]:.1f},{l["mean_policy_lag"]:.2f},{l["max_policy_lag"]},{r["inserted"]}')
PY
    echo "done: $mode samples_per_insert=$spi N=$n" >&2
  done
done
python3 - "$csv" > "$root/docs/scaling.md" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
cols = ["mode", "samples_per_insert", "actors", "env_steps_per_s", "learner_steps_per_s", "gradient_steps_per_episode", "mean_policy_lag", "max_policy_lag", "env_steps", "played", "wall_s"]
print("| " + " | ".join(cols) + " |")
print("|" + "---|" * len(cols))
for r in rows:
    print("| " + " | ".join(r[c] for c in cols) + " |")
PY
"${CARGO_TARGET_DIR:-$root/target}/release/lab" plot-scaling "$csv" --out "$root/docs/scaling.png"
cat "$root/docs/scaling.md"
