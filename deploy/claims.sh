#!/usr/bin/env bash
# The paper-claims matrix (docs/claims.md): 13 method x task cells, seeds 1, 2, 3, in the
# learnable profile with its levers (configs/learnable/<task>/, 1e6 env steps as the
# paper) and without them (configs/learnable/without-levers/, 500k env steps), through
# `lab sweep` (two jobs at a time; finished runs are skipped and stopped ones resume,
# so calling it again goes on); then the figures like the paper's and the table of runs:
#   docs/results/claims/<variant>/fig2  Lift: SAC, DIAYN, EBE-AC(0.1), EBE-AC(0.2)+DIAYN
#                                       (curves.png: Fig. 2; terms.png: Fig. 7)
#   docs/results/claims/<variant>/fig5  Lift: the same with SAC+z and DIAYN+z
#   docs/results/claims/<variant>/fig6  Lift: EBE-AC's epsilons, multiple epsilon, w_z = 0
#   docs/results/claims/<variant>/fig9  Drag: SAC, DIAYN, EBE-AC(0.1), EBE-AC(0.2)+DIAYN
#   each also against episodes (<fig>-episodes/), and docs/results/claims/runs.csv (a
#   row per finished run: variant, config, method, task, seed and its figures) with
#   docs/results/claims/<variant>/results.md (per cell: mean +- std over seeds) and
#   docs/results/claims/compute.md (wall time per run by cell, total), and per variant
#   docs/results/claims/<variant>/claim_statistics.md (each claim's cells and per-seed
#   comparisons, from docs/results/claims/claim_statistics.py).
# Committed runs are copied into runs/claims*/ where missing: the finished ones
# (docs/results/claims/runs/), so a fresh clone draws them, and the stopped ones
# (docs/results/claims/stopped/, compacted by `learner compact`), so the sweep goes on with
# them. With --figures-only no run starts: the figures of the runs there are, and the
# tables of the runs finished so far. MKL chooses its kernels by the CPU's features on any
# vendor, as in every binary (learning/src/kernels.rs); --mkl-dispatch vendor gives MKL its
# own vendor check back (EBE_MKL_DISPATCH=vendor: slower on AMD, rounds as before 2026-12-25's
# builds did without the preloaded library).
# Usage: deploy/claims.sh [--variant levers|without-levers|all] [--jobs N] [--figures-only]
#                         [--mkl-dispatch features|vendor]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
variant=all
jobs=2
train=1
mkl=features
# The value after a flag, or exit 2 naming the flag and what it needs.
value() { [[ -n $3 ]] || { echo "claims.sh: $1 needs $2" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case $1 in
    --variant) value "$1" "a value" "${2:-}"; variant=$2; shift 2 ;;
    --jobs) value "$1" "a number" "${2:-}"; jobs=$2; shift 2 ;;
    --figures-only) train=0; shift ;;
    --mkl-dispatch) value "$1" "a value" "${2:-}"; mkl=$2; shift 2 ;;
    *) echo "claims.sh: unknown argument $1 (expected --variant V, --jobs N, --figures-only or --mkl-dispatch D)" >&2; exit 2 ;;
  esac
done
case $variant in
  levers) variants=(levers) ;;
  without-levers) variants=(without-levers) ;;
  all) variants=(levers without-levers) ;;
  *) echo "claims.sh: --variant: expected levers, without-levers or all, got $variant" >&2; exit 2 ;;
esac
[[ $jobs =~ ^[1-9][0-9]*$ ]] || { echo "claims.sh: --jobs: expected a positive integer, got $jobs" >&2; exit 2; }
case $mkl in
  features) dispatch=() ;;
  vendor) dispatch=(env EBE_MKL_DISPATCH=vendor) ;;
  *) echo "claims.sh: --mkl-dispatch: expected features or vendor, got $mkl" >&2; exit 2 ;;
esac

"$root/deploy/bootstrap.sh" >&2
cd "$root"
lab=${CARGO_TARGET_DIR:-$root/target}/release/lab
lift=(sac sac_z diayn diayn_z ebe_ac ebe_ac_eps02 ebe_ac_diayn ebe_ac_wz0 ebe_ac_multi_eps)
drag=(sac diayn ebe_ac ebe_ac_diayn)

# The config file, run directory prefix, runs directory and budget of a cell.
config() { # variant task method
  if [ "$1" = levers ]; then echo "configs/learnable/$2/$3.toml"; else echo "configs/learnable/without-levers/$2-$3.toml"; fi
}
prefix() { if [ "$1" = levers ]; then echo "$2-$3"; else echo "without-levers-$2-$3"; fi; }
runs_dir() { if [ "$1" = levers ]; then echo runs/claims; else echo runs/claims-without-levers; fi; }
steps() { if [ "$1" = levers ]; then echo 1000000; else echo 500000; fi; }

# Committed runs count as finished (their report and config say so; the held-out
# evaluation is cached in final_eval.json) or as stopped (a compacted checkpoint, which
# `train-local --resume` rebuilds): copied back where the sweep looks for them.
for d in docs/results/claims/runs/*/ docs/results/claims/stopped/*/; do
  [ -d "$d" ] || continue
  name=$(basename "$d")
  case $name in without-levers-*) to=runs/claims-without-levers ;; *) to=runs/claims ;; esac
  [ -e "$to/$name" ] || { mkdir -p "$to"; cp -r "$d" "$to/$name"; }
done
# The SAC runs without the levers of docs/learnable.md are this matrix's SAC cells (the
# same configs, budget and seeds; SAC's update has not changed since, EBE-AC's has), moved
# to this matrix's runs directory.
for d in docs/results/learnable/runs/without-levers-pick-and-*-sac-s*/; do
  [ -d "$d" ] || continue
  to=runs/claims-without-levers/$(basename "$d")
  [ -e "$to" ] && continue
  mkdir -p runs/claims-without-levers
  cp -r "$d" "$to"
  sed -i 's|^runs_dir = "runs/learnable"$|runs_dir = "runs/claims-without-levers"|' "$to/config.toml"
done

for v in "${variants[@]}"; do
  args=()
  for m in "${lift[@]}"; do args+=(--config "$(config "$v" pick-and-lift "$m")"); done
  for m in "${drag[@]}"; do args+=(--config "$(config "$v" pick-and-drag "$m")"); done
  sweep=("$lab" sweep "${args[@]}" --seeds 1,2,3 --out "$(runs_dir "$v")"
    --set "train.total_env_steps=$(steps "$v")")
  if [ "$train" = 1 ]; then
    "${dispatch[@]}" "${sweep[@]}" --jobs "$jobs"
  fi
  # The results table of the runs finished so far (all of them after a whole sweep).
  "${sweep[@]}" --report-only >/dev/null || echo "[claims] $(runs_dir "$v"): no results table (above: why)" >&2
done

# The figures: each over the finished runs of its cells, as the sweep's results.csv (just
# written by --report-only) lists them: a row per finished run, config and seed first.
figure() { # variant name task methods...
  local v=$1 name=$2 task=$3; shift 3
  local dirs=() m seed csv
  csv=$(runs_dir "$v")/results.csv
  [ -f "$csv" ] || return 0
  for m in "$@"; do
    for seed in 1 2 3; do
      if grep -q "^$(prefix "$v" "$task" "$m"),[^,]*,[^,]*,$seed," "$csv"; then
        dirs+=("$(runs_dir "$v")/$(prefix "$v" "$task" "$m")-s$seed")
      fi
    done
  done
  [ ${#dirs[@]} -gt 0 ] || return 0
  local out=docs/results/claims/$v/$name
  "$lab" plot "${dirs[@]}" --out "$out" >/dev/null
  "$lab" plot "${dirs[@]}" --x episodes --out "$out-episodes" >/dev/null
  echo "[claims] $out: ${#dirs[@]} runs" >&2
}
mkdir -p docs/results/claims
table=docs/results/claims/runs.csv
header=
rows=()
for v in "${variants[@]}"; do
  figure "$v" fig2 pick-and-lift sac diayn ebe_ac ebe_ac_diayn
  figure "$v" fig5 pick-and-lift sac sac_z diayn diayn_z ebe_ac ebe_ac_diayn
  figure "$v" fig6 pick-and-lift ebe_ac ebe_ac_eps02 ebe_ac_diayn ebe_ac_wz0 ebe_ac_multi_eps
  figure "$v" fig9 pick-and-drag sac diayn ebe_ac ebe_ac_diayn
  csv=$(runs_dir "$v")/results.csv
  if [ -f "$csv" ]; then
    mkdir -p "docs/results/claims/$v"
    cp "$(runs_dir "$v")/results.md" "docs/results/claims/$v/results.md"
    header=$(head -n 1 "$csv")
    while IFS= read -r line; do rows+=("$v,$line"); done < <(tail -n +2 "$csv")
  fi
done
if [ -n "$header" ]; then
  { echo "variant,$header"; printf '%s\n' "${rows[@]}"; } > "$table"
  echo "[claims] $table: ${#rows[@]} runs" >&2
  # The compute: wall time per run by cell (two runs at a time on this machine), and total.
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
    { key = $col["variant"] " | " $col["task"] " | " $col["method"]; n[key]++
      w[key] += $col["wall_s"]; total += $col["wall_s"]; runs++ }
    END {
      print "| variant | task | method | runs | wall min per run | wall h |"
      print "|---|---|---|---|---|---|"
      for (k in n) printf "| %s | %d | %.1f | %.2f |\n", k, n[k], w[k] / n[k] / 60, w[k] / 3600 | "sort"
      close("sort")
      printf "\nTotal: %d runs, %.1f h of run wall time (two at a time: about %.1f h on the clock).\n", runs, total / 3600, total / 7200
    }' "$table" > docs/results/claims/compute.md
  echo "[claims] docs/results/claims/compute.md" >&2
  # The statistics each claim is judged on, per variant (docs/claims.md quotes them).
  for v in "${variants[@]}"; do
    out=docs/results/claims/$v/claim_statistics.md
    [ -d "docs/results/claims/$v" ] || continue
    python3 docs/results/claims/claim_statistics.py "$v" > "$out"
    echo "[claims] $out" >&2
  done
fi
