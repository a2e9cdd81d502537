#!/usr/bin/env bash
# The main job: a distributed run on this machine. Sets up and builds if needed
# (deploy/bootstrap.sh), then starts the replay process, the learner and N actors (their
# seeds derive from the config's master seed and their index), shows a live progress
# bar on a terminal (the learner's log otherwise), and stops everything cleanly at the end of the run or on Ctrl-C. Exits
# non-zero if any process failed (130 after Ctrl-C). A dead actor is restarted; a dead
# replay or learner stops the run, naming it. Results: runs/<run-id>/ (config, CSVs, checkpoint,
# counters/, logs/).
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
# A shell started from a script's `cmd &` (or with `trap "" INT`) inherits SIGINT, and maybe
# SIGTERM and SIGHUP, ignored, and bash cannot trap a signal ignored at its start: start
# again with them at their defaults, so that Ctrl-C and kill reach the traps below.
if (( 0x$(awk '/^SigIgn/ { print $2 }' /proc/$$/status) & 0x4003 )); then
  exec env --default-signal=SIGINT,SIGTERM,SIGHUP "$0" "$@"
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
actors=
config=
sets=()
run_id=
resume=
here=
listen=
connect=
host=$(hostname)
runs_flag=
if [[ $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then
  actors=$1
  shift
fi
bad() { echo "deploy/local.sh: $*" >&2; exit 2; }
# The value after a flag, or exit 2 naming the flag and what it needs.
value() { [[ $# -ge 3 && -n $3 ]] || bad "$1 needs $2 (see --help)"; }
while [[ $# -gt 0 ]]; do
  case $1 in
    --config) value "$1" "a file" "${2:-}"; config=$2; shift 2 ;;
    --set) value "$1" "KEY=VALUE" "${2:-}"; sets+=(--set "$2"); shift 2 ;;
    --run-id) value "$1" "a name" "${2:-}"; run_id=$2; shift 2 ;;
    --resume) value "$1" "a run directory" "${2:-}"; resume=$2; shift 2 ;;
    --actors) value "$1" "actor indices, e.g. 1,2" "${2:-}"; here=$2; shift 2 ;;
    --listen) value "$1" "a Zenoh endpoint, e.g. tcp/0.0.0.0:7447" "${2:-}"; listen=$2; shift 2 ;;
    --connect) value "$1" "a Zenoh endpoint, e.g. tcp/10.0.0.1:7447" "${2:-}"; connect=$2; shift 2 ;;
    --host) value "$1" "a name" "${2:-}"; host=$2; shift 2 ;;
    --runs) value "$1" "a directory" "${2:-}"; runs_flag=$2; shift 2 ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) echo "deploy/local.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [[ -n $resume ]]; then
  if [[ -n $config || -n $run_id ]]; then
    echo "deploy/local.sh: --resume takes the run's own config and id (no --config, --run-id)" >&2
    exit 2
  fi
  if [[ ! -f $resume/config.toml ]]; then
    echo "deploy/local.sh: --resume $resume: expected a run directory with config.toml" >&2
    exit 2
  fi
  resume=$(cd "$resume" && pwd)
  config=$resume/config.toml
  run_id=$(basename "$resume")
  runs=$(dirname "$resume")
else
  if [[ -z $config ]]; then
    config=$root/configs/learnable/pick-and-lift/ebe_ac.toml
    echo "no --config: $config, shortened to 50,000 env steps (--set train.total_env_steps=... for more)" >&2
    sets=(--set train.total_env_steps=50000 "${sets[@]}")
  fi
  name=$(basename "$(dirname "$config")")-$(basename "$config" .toml)
  run_id=${run_id:-$name-$(date +%Y%m%d-%H%M%S)}
  runs=$root/runs
  [[ -n $runs_flag ]] && runs=$(realpath -m "$runs_flag")
fi
[[ -n $listen && -n $connect ]] && bad "--listen and --connect: a host is either the learner's (--listen) or an actors' host (--connect)"
[[ -n $resume && ( -n $connect || -n $listen ) ]] && bad "--resume across hosts is not supported yet: resume the run on one host (deploy/local.sh N --resume DIR runs all N actors here)"
[[ -n $connect && -z $here ]] && bad "--connect needs --actors LIST: the actor indices this host runs"
if [[ -n $here && ! $here =~ ^[0-9]+(,[0-9]+)*$ ]]; then bad "--actors $here: expected actor indices such as 0 or 1,2"; fi
[[ -n $actors ]] && sets+=(--set "runtime.actors=$actors")

"$root/deploy/bootstrap.sh"
bin=$root/target/release
run_dir=$runs/$run_id
[[ -e $runs && ! -d $runs ]] && bad "$runs: exists and is not a directory (runs go there)"
common=(--config "$config" --set "runtime.iceoryx2_config=\"$root/configs/iceoryx2.toml\"" "${sets[@]}"
  --set "runtime.run_id=\"$run_id\"" --set "train.runs_dir=\"$runs\"")
# Bad input stops here with exit code 2: nothing started, nothing written.
resolved=$("$bin/learner" check "${common[@]}")
# One source of truth for the actor count: N if given, else the config's runtime.actors
# (a --set included).
actors=$(awk '/^\[runtime\]/ { r = 1; next } /^\[/ { r = 0 } r && $1 == "actors" { print $3 }' <<< "$resolved")
if [[ -z $resume && -e $run_dir/config.toml ]]; then
  bad "$run_dir: a run with this id exists: choose another --run-id, or go on with it: --resume $run_dir"
elif [[ -z $resume && -d $run_dir ]] && [[ -n $(find "$run_dir" -mindepth 1 \( -path "$run_dir/logs" -o -path "$run_dir/counters" -o -path "$run_dir/.lock" \) -prune -o \( -type f -o -xtype f \) -print -quit) ]]; then
  bad "$run_dir: exists and holds files that are not a run's: nothing is overwritten (choose another --run-id)"
fi
# The process generation each actor goes on with (0 for a new run).
if [[ -n $resume ]]; then
  mapfile -t first_gens < <("$bin/learner" resume-check "$run_dir" "${sets[@]}")
  [[ ${#first_gens[@]} -gt 0 ]] || exit 2
  mode=(--resume)
else
  mapfile -t first_gens < <(for ((i = 0; i < actors; i++)); do echo 0; done)
  mode=()
fi
actors=${#first_gens[@]}
# The actors this host runs: --actors, else all of them.
if [[ -n $here ]]; then
  IFS=, read -ra ids <<< "$here"
  for i in "${ids[@]}"; do
    ((i < actors)) || bad "--actors $here: actor $i, but the run has $actors actor(s) (N, or runtime.actors)"
  done
else
  ids=()
  for ((i = 0; i < actors; i++)); do ids+=("$i"); done
fi

# Everything checked (read only so far). One launch per run directory: an flock on
# $run_dir/.lock, held by this script and, by inheritance (EBE_RUN_LOCK_FD), by every
# process it starts, until the last one exits; the kernel drops it when they die, so a
# kill -9 leaves no stale lock.
mkdir -p "$run_dir"
exec 9>> "$run_dir/.lock"
if ! flock -n 9; then
  bad "$run_dir: in use by another launch (pid $(head -c 20 "$run_dir/.lock" 2> /dev/null)): nothing was started or written; wait for it or stop it first"
fi
echo $$ > "$run_dir/.lock"
export EBE_RUN_LOCK_FD=9
# This launch's identity, part of every service name: a process started for this run id by
# anyone else (another launch, by hand) cannot join it.
EBE_LAUNCH=$(od -An -N4 -tx1 /dev/urandom | tr -d ' \n')
export EBE_LAUNCH
mkdir -p "$run_dir/logs"
cd "$root"

names=()
logs=()
pids=()
gens=()
restarts=()
start() { # slot name generation command...
  local slot=$1 name=$2 gen=$3; shift 3
  local log=$name
  [[ $gen != 0 ]] && log=$name.g$gen
  "$@" >> "$run_dir/logs/$log.out" 2>> "$run_dir/logs/$log.log" &
  names[$slot]=$name
  logs[$slot]=$run_dir/logs/$log.log
  pids[$slot]=$!
  gens[$slot]=$gen
}
# Logs are appended to on resume: show only this attempt's part.
log_start=$(stat -c %s "$run_dir/logs/learner.log" 2> /dev/null || echo 0)
# Slot 1 is the process whose end ends the run here: the learner, or on an actors' host
# the bridge (it ends on the learner's shutdown).
if [[ -z $connect ]]; then
  start 0 replay 0 "$bin/replay" run "${common[@]}" "${mode[@]}"
  start 1 learner 0 "$bin/learner" run "${common[@]}" "${mode[@]}" --json
  what="replay, learner and ${#ids[@]} of $actors actor(s)"
else
  pids[0]=0
  start 1 bridge 0 "$bin/bridge" run "${common[@]}" --side actors --host "$host" --connect "$connect"
  what="the bridge to $connect and ${#ids[@]} of $actors actor(s)"
fi
for i in "${ids[@]}"; do
  start $((i + 2)) "actor-$i" "${first_gens[$i]}" "$bin/actor" run "${common[@]}" --actor "$i" --generation "${first_gens[$i]}"
  restarts[$((i + 2))]=0
done
if [[ -n $listen ]]; then
  start $((actors + 2)) bridge 0 "$bin/bridge" run "${common[@]}" --side learner --host "$host" --listen "$listen"
  what="$what, and the bridge on $listen"
fi
verb=started
[[ -n $resume ]] && verb=resumed
echo "run $run_id (launch $EBE_LAUNCH, host $host): $what $verb; logs in $run_dir/logs" >&2
# Progress: a live bar on a terminal, the learner's log otherwise (the bridge's on an
# actors' host).
if [[ -n $connect ]]; then
  tail -F "$run_dir/logs/bridge.log" 2> /dev/null &
elif [[ -t 2 ]]; then
  "$bin/learner" progress "$run_dir" --pid "${pids[1]}" &
else
  tail -c +$((log_start + 1)) -F "$run_dir/logs/learner.log" 2> /dev/null &
fi
tail_pid=$!

# A process that ended the run by dying: its name, exit code and last log lines.
died() { # slot status
  if [[ ${names[$1]} == learner && $2 == 130 ]]; then
    echo "learner stopped before the end (exit 130; it saved the run as it stood): stopping the run" >&2
    return
  elif (($2 > 128)); then
    echo "${names[$1]} died (exit $2, signal $(($2 - 128))): stopping the run; the end of ${logs[$1]}:" >&2
  else
    echo "${names[$1]} failed (exit $2): stopping the run; the end of ${logs[$1]}:" >&2
  fi
  tail -n 5 "${logs[$1]}" 2> /dev/null | sed 's/^/  /' >&2 || true
  # A full disk also silences the process's own log: name it here.
  local free
  free=$(df --output=avail "$run_dir" 2> /dev/null | tail -n 1 | tr -d ' ')
  if [[ $free =~ ^[0-9]+$ ]] && ((free < 1024)); then
    echo "  the disk of $run_dir has $free KiB free (No space left on device): free space, then go on with the last checkpoint" >&2
  fi
}
stopping=0
stop_since=
stop_all() {
  stopping=1
  stop_since=${stop_since:-$SECONDS}
  for pid in "${pids[@]}"; do [[ $pid != 0 ]] && kill -TERM "$pid" 2> /dev/null || true; done
}
interrupted=0
# Ctrl-C, a kill, or a closed terminal (SIGHUP to the whole job; the echo may then have
# nowhere to go).
trap '{ echo "stopping: the learner saves the run as it stands" >&2; } 2> /dev/null || true; interrupted=1; stop_all' INT TERM HUP

# Supervise until the learner (the bridge, on an actors' host) ends the run: a dead actor
# is restarted (a new generation with fresh seed streams; its unfinished episode never
# reached replay); a dead replay or bridge stops the run.
failed=0
max_restarts=5
learner_pid=${pids[1]}
while kill -0 "$learner_pid" 2> /dev/null; do
  for k in "${!pids[@]}"; do
    pid=${pids[$k]}
    [[ $pid == 0 || $k == 1 ]] && continue
    kill -0 "$pid" 2> /dev/null && continue
    status=0
    wait "$pid" || status=$?
    pids[$k]=0
    [[ $status == 0 || $stopping == 1 ]] && continue
    name=${names[$k]}
    if [[ $name == actor-* && ${restarts[$k]} -lt $max_restarts ]]; then
      gen=$((gens[$k] + 1))
      restarts[$k]=$((restarts[$k] + 1))
      echo "$name died (exit $status): restarting it (generation $gen)" >&2
      start "$k" "$name" "$gen" "$bin/actor" run "${common[@]}" --actor "${name#actor-}" --generation "$gen"
    else
      died "$k" "$status"
      failed=1
      stop_all
    fi
  done
  # A terminal's Ctrl-C reaches this sleep too: under set -e its exit status would end the
  # script before the learner has saved.
  # A learner that does not stop within a minute of being asked (stopped with SIGSTOP,
  # or hung) is killed: a TERM is held while a process is stopped, so it is woken first.
  if [[ $stopping == 1 ]] && ((SECONDS - stop_since > 60)); then
    echo "the learner did not stop within 60 s of being asked (stopped or stalled?): killing it; the run stays as its last checkpoint left it" >&2
    kill -CONT "$learner_pid" 2> /dev/null || true
    kill -KILL "$learner_pid" 2> /dev/null || true
    failed=1
  fi
  sleep 0.5 || true
done
status=0
wait "$learner_pid" || status=$?
pids[1]=0
if [[ $status != 0 && $stopping == 0 ]]; then
  died 1 "$status"
  failed=1
  stop_all
fi
# The others exit on the learner's shutdown; give them a moment, then make sure.
for k in "${!pids[@]}"; do
  pid=${pids[$k]}
  [[ $pid == 0 ]] && continue
  for _ in $(seq 25); do kill -0 "$pid" 2> /dev/null || break; sleep 0.2 || true; done
  kill -TERM "$pid" 2> /dev/null || true
  for _ in $(seq 15); do kill -0 "$pid" 2> /dev/null || break; sleep 0.2 || true; done
  kill -KILL "$pid" 2> /dev/null || true
  status=0
  wait "$pid" || status=$?
  if [[ $status != 0 && $failed == 0 && $interrupted == 0 ]]; then
    if [[ ${names[$k]} == actor-* ]]; then
      # The learner has saved the run: an actor lost at shutdown loses nothing.
      echo "${names[$k]} exited with $status after the run ended (nothing lost): see ${logs[$k]}" >&2
    else
      echo "${names[$k]} failed (exit $status): see ${logs[$k]}" >&2
      failed=1
    fi
  fi
done
kill "$tail_pid" 2> /dev/null || true
wait "$tail_pid" 2> /dev/null || true
# The summary reaches the user even when stdout went away with Ctrl-C (`| tee log`: tee
# dies too): a write to a closed pipe fails instead of killing this script, and the line
# goes to stderr instead.
trap '' PIPE
say() { { echo "$*"; } 2> /dev/null || echo "$*" >&2 || true; }
if [[ -f $run_dir/counters/learner.json ]]; then
  say "learner: $(cat "$run_dir/counters/learner.json")"
  say "replay:  $(cat "$run_dir/counters/replay.json" 2> /dev/null)"
fi
say "results in $run_dir"
if [[ $interrupted == 1 || $failed == 1 ]] && [[ -f $run_dir/checkpoints/latest ]]; then
  say "go on with: deploy/local.sh --resume $run_dir"
fi
if [[ $failed == 0 && $interrupted == 1 ]]; then exit 130; fi
exit $failed
