#!/usr/bin/env bash
# The difficulty dial (docs/exploration.md): each regime of configs/exploration/<regime>/
# with SAC, SAC+z, EBE-AC(0.1) and EBE-AC(0.2)+DIAYN on Pick-and-Lift, seeds 4, 5, 6 (no
# setting was chosen on them), the paper's 1e6 env steps, through `lab sweep` into
# runs/exploration/<regime>/ (finished runs skipped, stopped ones resumed, so calling it
# again goes on). Each finished run's small files (config, report, eval.csv, held-out
# evaluation, gzipped episodes/updates CSVs) are packed into
# docs/results/exploration/runs/<regime>/ and copied back from there on a fresh clone;
# then docs/results/exploration/runs.csv (a row per finished run) and runs.md (regime x
# method: held-out success, mean +- std and per seed) from
# docs/results/exploration/dial_table.py. With --figures-only no run starts.
# Seeds run one after the other (the four methods of seed 4 first), so that a dial cut off
# mid-way has whole method comparisons. --bin runs copies of the binaries (a directory
# with `lab` and `learner`), so that rebuilding target/ meanwhile does not touch the jobs.
# Usage: deploy/exploration.sh [--regime NAME|all] [--jobs N] [--bin DIR] [--figures-only]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
regimes=(cartesian-no-expert cartesian-expert-0.05 joint-velocity-expert)
methods=(sac sac_z ebe_ac ebe_ac_diayn)
regime=all
jobs=2
train=1
bin=""
value() { [[ -n $3 ]] || { echo "exploration.sh: $1 needs $2" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case $1 in
    --regime) value "$1" "a regime or all" "${2:-}"; regime=$2; shift 2 ;;
    --jobs) value "$1" "a number" "${2:-}"; jobs=$2; shift 2 ;;
    --bin) value "$1" "a directory with the lab and learner binaries" "${2:-}"; bin=$2; shift 2 ;;
    --figures-only) train=0; shift ;;
    *) echo "exploration.sh: unknown argument $1 (expected --regime R, --jobs N, --bin DIR or --figures-only)" >&2; exit 2 ;;
  esac
done
if [ "$regime" != all ]; then
  [[ " ${regimes[*]} " == *" $regime "* ]] || { echo "exploration.sh: --regime: expected all or one of ${regimes[*]}, got $regime" >&2; exit 2; }
  regimes=("$regime")
fi
[[ $jobs =~ ^[1-9][0-9]*$ ]] || { echo "exploration.sh: --jobs: expected a positive integer, got $jobs" >&2; exit 2; }

"$root/deploy/bootstrap.sh" >&2
cd "$root"
bin=${bin:-${CARGO_TARGET_DIR:-$root/target}/release}
[ -x "$bin/lab" ] && [ -x "$bin/learner" ] || { echo "exploration.sh: --bin: expected a directory with the lab and learner binaries, got $bin" >&2; exit 2; }
committed=docs/results/exploration/runs

# A finished run's small files into the repository (once).
pack() { # run_dir dest
  local src=$1 dest=$2 f
  [ -e "$dest/report.json" ] && return 0
  mkdir -p "$dest"
  for f in config.toml report.json eval.csv final_eval.json; do
    [ -f "$src/$f" ] && cp "$src/$f" "$dest/"
  done
  for f in episodes.csv updates.csv; do
    [ -f "$src/$f" ] && gzip -9nc "$src/$f" > "$dest/$f.gz"
  done
  echo "[exploration] packed $dest" >&2
}

for r in "${regimes[@]}"; do
  out=runs/exploration/$r
  # Committed runs count as finished: copied back where the sweep looks for them.
  for d in "$committed/$r"/*/; do
    [ -d "$d" ] || continue
    [ -e "$out/$(basename "$d")" ] || { mkdir -p "$out"; cp -r "$d" "$out/$(basename "$d")"; }
  done
  args=()
  for m in "${methods[@]}"; do args+=(--config "configs/exploration/$r/pick-and-lift-$m.toml"); done
  sweep=("$bin/lab" sweep "${args[@]}" --out "$out" --set train.total_env_steps=1000000)
  if [ "$train" = 1 ]; then
    for seed in 4 5 6; do "${sweep[@]}" --seeds "$seed" --jobs "$jobs"; done
  fi
  "${sweep[@]}" --seeds 4,5,6 --report-only >/dev/null || echo "[exploration] $out: no results table (above: why)" >&2
  if [ -f "$out/results.csv" ]; then
    # The sweep's table lists the finished runs: config label first, seed fourth.
    while IFS=, read -r label _ _ seed _; do
      pack "$out/$label-s$seed" "$committed/$r/$label-s$seed"
    done < <(tail -n +2 "$out/results.csv")
  fi
done
python3 docs/results/exploration/dial_table.py runs/exploration docs/results/exploration
