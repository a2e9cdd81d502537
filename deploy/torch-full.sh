# The full torch==2.13.0 wheel in a venv of its own, for `source`: torch_full_venv sets
# $full to it, creating it under $EBE_CACHE on first use (~4.7 GB, ~2 min). The Python
# references need it (deploy/bench-update.sh's PyTorch anchor, deploy/sb3.sh's
# Stable-Baselines3): torch's Python package imports cuDNN and the rest, which the lean
# libtorch venv of deploy/bootstrap.sh leaves out.
torch_full_venv() {
  full=${EBE_CACHE:-$HOME/.cache/ebe-ac}/torch-full-2.13.0
  if [ ! -f "$full/.complete" ]; then
    echo "[torch] installing the full torch==2.13.0 into $full" >&2
    rm -rf "$full"
    python3 -m venv "$full"
    "$full/bin/pip" install --quiet --disable-pip-version-check torch==2.13.0
    touch "$full/.complete"
  fi
}
