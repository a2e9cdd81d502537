#!/usr/bin/env bash
# Builds, then runs every candidate on one core, interleaved, R times (default 3); one
# JSON line each (docs/results/speed/gemm-candidates.jsonl). Needs deploy/bootstrap.sh
# (libtorch) and Debian's libopenblas0-serial and libblis4-serial.
# Usage: docs/results/speed/gemm-candidates/run.sh [R]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
torch=$(readlink -f "$here/../../../../.libtorch")/lib/libtorch_cpu.so
bin=$here/target/release/gemm-candidates
cargo build --release --quiet --manifest-path "$here/Cargo.toml" >&2
for r in $(seq "${1:-3}"); do for h in 64 128; do
  taskset -c 1 "$bin" "$torch" mkl $h 2000 | sed 's/"mkl"/"mkl_features"/'
  BENCH_MKL_VENDOR=1 taskset -c 1 "$bin" "$torch" mkl $h 2000 | sed 's/"mkl"/"mkl_vendor"/'
  taskset -c 1 "$bin" "$torch" openblas $h 2000 | sed 's/"openblas"/"openblas_coretype_haswell"/'
  env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE taskset -c 1 "$bin" "$torch" openblas $h 2000 | sed 's/"openblas"/"openblas_auto"/'
  taskset -c 1 "$bin" "$torch" blis $h 2000
  taskset -c 1 "$bin" "$torch" gemm $h 2000
  taskset -c 1 "$bin" "$torch" matrixmultiply $h 2000
done; done
