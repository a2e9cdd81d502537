#!/usr/bin/env bash
# Set-up of a fresh machine of this kind, then a release build of the workspace.
# Idempotent: a second call takes seconds (cached venv, incremental cargo build).
#
# libtorch for tch 0.26 is PyTorch 2.13.0. No libtorch archive can be downloaded here, so
# it comes from the PyPI wheel: `torch --no-deps` plus the two small CUDA runtime wheels
# its CPU library links (docs/runtime.md, libtorch), 1.2 GB, in a venv cached under
# $EBE_CACHE (default ~/.cache/ebe-ac) and linked into the project as .libtorch, which
# .cargo/config.toml hands to torch-sys. Binaries carry an rpath to it: nobody sets
# LIBTORCH or LD_LIBRARY_PATH.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cache=${EBE_CACHE:-$HOME/.cache/ebe-ac}
venv=$cache/torch-2.13.0
log() { printf '[bootstrap] %s\n' "$*" >&2; }

command -v cargo >/dev/null || { log "cargo not found (this machine kind ships rustup's toolchain)"; exit 1; }
command -v python3 >/dev/null || { log "python3 not found"; exit 1; }

if [ ! -f "$venv/.complete" ]; then
  log "installing libtorch (PyPI torch==2.13.0, CPU libraries) into $venv"
  rm -rf "$venv"
  mkdir -p "$cache"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps \
    torch==2.13.0 nvidia-cuda-runtime==13.0.96 nvidia-cuda-cupti==13.0.85
  touch "$venv/.complete"
fi
torch_dir=$(ls -d "$venv"/lib/python3*/site-packages/torch | head -n 1)
[ -f "$torch_dir/lib/libtorch_cpu.so" ] || { log "no libtorch_cpu.so in $torch_dir: remove $venv and retry"; exit 1; }
ln -sfn "$torch_dir" "$root/.libtorch"

# Charts need a TrueType font (plotters via ab_glyph): Debian's DejaVu Sans.
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] && command -v apt-get >/dev/null; then
  log "installing fonts-dejavu-core (for the PNG charts)"
  (apt-get update -qq && apt-get install -y -qq fonts-dejavu-core) >/dev/null 2>&1 || log "could not install fonts-dejavu-core: charts will fail"
fi

log "building the workspace (release)"
cd "$root"
cargo build --release --workspace --locked
