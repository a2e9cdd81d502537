#!/usr/bin/env bash
# Two hosts on one machine, joined by two bridges over loopback TCP (docs/hosts.md): host
# "a" runs replay, the learner, actor 0 and the learner's bridge in this project's iceoryx2
# domain; host "b" runs actors 1 and 2 and the actors' bridge in a second domain
# (configs/iceoryx2-second-host.toml: its own root path and shared-memory prefix, as
# another machine would have). Each host is a deploy/local.sh launch of its own. A short
# Pick-and-Lift run; then one JSON line, last, with what crossed the bridge.
#
# Usage: deploy/two-hosts.sh [--json] [--netns] [--remote N] [--set section.key=value ...]
#   --json    print only the JSON line (the launches' output goes to their logs)
#   --remote N  actors on host b (default 2; host a always runs actor 0)
#   --netns   each host in a network namespace of its own, joined by a veth pair
#             (10.231.0.1 and .2), instead of both on loopback (needs ip netns, as root)
#   --set     passed to both hosts (default: 6,000 env steps of the learnable Pick-and-Lift
#             SAC config, 2 eval episodes)
# JSON: published (by host b's actors), forwarded (by host b's bridge), received (by host
# a's bridge), inserted (by replay, of host b's actors), lost (published - inserted),
# transitions_per_s (received by host a's bridge) and env_steps_per_s over the learner's wall
# time, episodes per actor, and both
# hosts' exit codes.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
json=0
netns=0
remote=2
sets=(--set train.total_env_steps=6000 --set train.eval_episodes=2)
bad() { echo "deploy/two-hosts.sh: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case $1 in
    --json) json=1; shift ;;
    --netns) netns=1; shift ;;
    --remote) [[ ${2:-} =~ ^[1-9][0-9]*$ ]] || bad "--remote needs a number of actors >= 1"; remote=$2; shift 2 ;;
    --set) [[ -n ${2:-} ]] || bad "--set needs KEY=VALUE"; sets+=(--set "$2"); shift 2 ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) bad "unknown argument '$1' (see --help)" ;;
  esac
done
"$root/deploy/bootstrap.sh"
n=$((remote + 1))
config=$root/configs/learnable/pick-and-lift/sac.toml
run_id=two-hosts-$(date +%Y%m%d-%H%M%S)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
endpoint=tcp/127.0.0.1:$port
in_a=()
in_b=()
if [[ $netns == 1 ]]; then
  command -v ip > /dev/null || bad "--netns: ip (iproute2) not found"
  ns_a=ebe$$a
  ns_b=ebe$$b
  cleanup() { ip netns del "$ns_a" 2> /dev/null || true; ip netns del "$ns_b" 2> /dev/null || true; }
  trap cleanup EXIT
  { ip netns add "$ns_a" && ip netns add "$ns_b"; } 2> /dev/null || bad "--netns: cannot create network namespaces (root needed)"
  ip link add "v$ns_a" type veth peer name "v$ns_b"
  ip link set "v$ns_a" netns "$ns_a"
  ip link set "v$ns_b" netns "$ns_b"
  ip -n "$ns_a" addr add 10.231.0.1/24 dev "v$ns_a"
  ip -n "$ns_b" addr add 10.231.0.2/24 dev "v$ns_b"
  for ns in "$ns_a" "$ns_b"; do
    ip -n "$ns" link set lo up
    ip -n "$ns" link set "v$ns" up
  done
  endpoint=tcp/10.231.0.1:$port
  in_a=(ip netns exec "$ns_a")
  in_b=(ip netns exec "$ns_b")
fi
runs_a=$root/runs
runs_b=$root/runs/host-b
out=$runs_a/$run_id.two-hosts.log
mkdir -p "$runs_a"
[[ $json == 1 ]] || echo "two hosts over $endpoint: run $run_id (host a: $runs_a/$run_id, host b: $runs_b/$run_id)" >&2

# Each host's launch in its own process group, as two terminals would have; Ctrl-C here
# reaches both.
set -m
${in_a[@]+"${in_a[@]}"} "$root/deploy/local.sh" "$n" --config "$config" "${sets[@]}" --run-id "$run_id" \
  --actors 0 --listen "$endpoint" --host a >> "$out" 2>&1 &
pid_a=$!
${in_b[@]+"${in_b[@]}"} "$root/deploy/local.sh" "$n" --config "$config" "${sets[@]}" --run-id "$run_id" --runs "$runs_b" \
  --set "runtime.iceoryx2_config=\"$root/configs/iceoryx2-second-host.toml\"" \
  --actors "$(seq -s, 1 "$remote")" --connect "$endpoint" --host b >> "$out" 2>&1 &
pid_b=$!
set +m
trap 'kill -INT -- -$pid_a -$pid_b 2> /dev/null || true' INT TERM HUP
[[ $json == 1 ]] || tail -F "$out" 2> /dev/null &
tail_pid=$!
[[ $json == 1 ]] && tail_pid=
code_a=0
code_b=0
wait "$pid_a" || code_a=$?
wait "$pid_b" || code_b=$?
[[ -n $tail_pid ]] && { kill "$tail_pid" 2> /dev/null || true; }

link=loopback
[[ $netns == 1 ]] && link=netns
python3 - "$runs_a/$run_id" "$runs_b/$run_id" "$code_a" "$code_b" "$link" "$n" << 'EOF'
import json, sys, pathlib
a, b = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
def counters(d, name):
    p = d / "counters" / f"{name}.json"
    return json.loads(p.read_text()) if p.exists() else {}
n = int(sys.argv[6])
actors_b = [counters(b, f"actor-{i}") for i in range(1, n)]
bridge_b, bridge_a = counters(b, "bridge-b"), counters(a, "bridge-a")
replay, learner = counters(a, "replay"), counters(a, "learner")
published = sum(c.get("published", 0) for c in actors_b)
inserted = sum(replay.get("per_actor_inserted", [0] * n)[1:n])
seconds = learner.get("wall_seconds") or float("nan")
print(json.dumps({
    "run": a.name,
    "link": sys.argv[5],
    "published": published,
    "forwarded": bridge_b.get("transitions_forwarded", 0),
    "received": bridge_a.get("transitions_received", 0),
    "inserted": inserted,
    "lost": published - inserted,
    "transitions_per_s": bridge_a.get("transitions_received", 0) / seconds,
    "env_steps_per_s": learner.get("env_steps", 0) / seconds,
    "episodes_per_actor": learner.get("per_actor_episodes"),
    "learner_steps": learner.get("learner_steps"),
    "exit_a": int(sys.argv[3]),
    "exit_b": int(sys.argv[4]),
}))
EOF
[[ $code_a == 0 && $code_b == 0 ]]
