#!/usr/bin/env bash
# Two hosts on one machine, joined by two bridges over loopback TCP (docs/hosts.md): host
# "a" runs replay, the learner, actor 0 and the learner's bridge in this project's iceoryx2
# domain; host "b" runs actors 1 and 2 and the actors' bridge in a second domain
# (configs/iceoryx2-second-host.toml: its own root path and shared-memory prefix, as
# another machine would have). Each host is a `lab launch` of its own (what
# deploy/local.sh runs), in a process group of its own. A short Pick-and-Lift run; then one
# JSON line, last, with what crossed the bridge.
#
# Usage: deploy/two-hosts.sh [--json] [--netns] [--remote N] [--set section.key=value ...]
#   --json    print only the JSON line (the launches' output goes to their log)
#   --remote N  actors on host b (default 2; host a always runs actor 0)
#   --netns   each host in a network namespace of its own, joined by a veth pair
#             (10.231.0.1 and .2), instead of both on loopback (needs ip netns, as root)
#   --set     passed to both hosts (default: 6,000 env steps of the learnable Pick-and-Lift
#             SAC config, 2 eval episodes)
# JSON: published (by host b's actors), forwarded (by host b's bridge), received (by host
# a's bridge), inserted (by replay, of host b's actors), lost (published - inserted),
# transitions_per_s (received by host a's bridge) and env_steps_per_s over the learner's
# wall time, episodes per actor, learner steps, and both hosts' exit codes.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
case ${1:-} in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
"$root/deploy/bootstrap.sh"
exec "${CARGO_TARGET_DIR:-$root/target}/release/lab" two-hosts --project "$root" "$@"
