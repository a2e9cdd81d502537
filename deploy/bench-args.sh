# The flags of the benchmark scripts, for `source`: bench_args NAME STEPS "$@" sets
# $steps (default STEPS) and $repeat (default 5) from --steps N and --repeat R, or exits 2
# naming the flag and what it expected.
bench_args() {
  local name=$1
  steps=$2
  repeat=5
  shift 2
  while [ $# -gt 0 ]; do
    case $1 in
      --steps | --repeat)
        [ $# -ge 2 ] || { echo "$name: $1 needs a number" >&2; exit 2; }
        if [ "$1" = --steps ]; then steps=$2; else repeat=$2; fi
        shift 2 ;;
      *) echo "$name: unknown argument $1 (expected --steps N or --repeat R)" >&2; exit 2 ;;
    esac
  done
  [[ $steps =~ ^[1-9][0-9]*$ ]] || { echo "$name: --steps: expected a positive integer, got $steps" >&2; exit 2; }
  [[ $repeat =~ ^[1-9][0-9]*$ ]] || { echo "$name: --repeat: expected a positive integer, got $repeat" >&2; exit 2; }
}
