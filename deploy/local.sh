#!/usr/bin/env bash
# The main job: a distributed run on this machine. Sets up and builds if needed
# (deploy/bootstrap.sh), then `lab launch` starts the replay process, the learner and N
# actors (their seeds derive from the config's master seed and their index), shows a live
# progress bar on a terminal (the learner's log otherwise), restarts a dead actor, stops
# the run naming a dead replay or learner, and on Ctrl-C (or SIGTERM, SIGHUP) lets the
# learner save the run. Exit 0, 1 after a failure, 2 for bad input, 130 after a signal.
# Results: runs/<run-id>/ (config, CSVs, checkpoint, counters/, logs/).
#
# Usage: deploy/local.sh [N] [--config FILE] [--set section.key=value ...] [--run-id ID]
#        deploy/local.sh [N] --resume runs/<id> [--set section.key=value ...]
#   N actors (default 1; on resume, the run's); without --config the learnable profile's
#   configs/learnable/pick-and-lift/ebe_ac.toml, shortened to 50,000 env steps (override
#   with --set train.total_env_steps=...); a --config runs as it says. --resume goes on
#   with a stopped run from its latest checkpoint (its config.toml plus any --set, e.g. a
#   larger train.total_env_steps). A new run never reuses an existing run directory.
# Across hosts (docs/hosts.md): N is then the run's actors on all hosts together, and
#   --actors LIST   the actor indices this host runs, e.g. 0 or 1,2 (default: all N)
#   --listen EP     this host runs replay and the learner, and a bridge that listens on
#                   Zenoh endpoint EP (e.g. tcp/0.0.0.0:7447) for the actors' hosts
#   --connect EP    this host runs only the actors of --actors, and a bridge that connects
#                   to the learner's host at EP; it ends when that bridge does
#   --host NAME     this host's name in the bridge's messages (default: hostname)
#   --runs DIR      where run directories go (default: runs/ of the project)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
case ${1:-} in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
"$root/deploy/bootstrap.sh"
exec "${CARGO_TARGET_DIR:-$root/target}/release/lab" launch --project "$root" "$@"
