#!/usr/bin/env bash
# The main job. Until the distributed runtime exists (Step 3), this runs the scripted-expert
# demo: set-up and build (deploy/bootstrap.sh), then the expert's success rate over 50
# seeded episodes and pictures of a state and of an expert episode, written to
# runs/<run-id>/.
#
# Usage: deploy/local.sh [N] [--config FILE] [--set section.key=value ...]
#   N (actors) is accepted for the command line of Step 3 and not used yet.
#   Default config: configs/pick-and-lift/expert.toml.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
config=$root/configs/pick-and-lift/expert.toml
sets=()
if [[ $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then
  shift
fi
while [[ $# -gt 0 ]]; do
  case $1 in
    --config) config=${2:?--config needs a file}; shift 2 ;;
    --set) sets+=(--set "${2:?--set needs KEY=VALUE}"); shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "deploy/local.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done

"$root/deploy/bootstrap.sh"
actor=$root/target/release/actor
run_dir=$root/runs/expert-$(date +%Y%m%d-%H%M%S)
mkdir -p "$run_dir"
"$actor" expert --config "$config" "${sets[@]}" --episodes 50 | tee "$run_dir/expert.txt"
"$actor" render --config "$config" "${sets[@]}" --out "$run_dir"
echo "results in $run_dir"
