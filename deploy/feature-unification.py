#!/usr/bin/env python3
"""Checks that building one crate (`cargo build --release -p bridge`) and the workspace do
not rebuild each other's dependencies: after a workspace build, each member alone and the
workspace again may compile workspace crates but no third-party one. Without the
`workspace-hack` crate (cargo hakari: the union of every dependency's features, depended
on by every member) they unify features differently and recompile zenoh, iceoryx2 and
torch-sys' wrapper each time. Exit 1 naming the crates that were recompiled."""
import re
import subprocess
import sys
import tomllib
from pathlib import Path

root = Path(__file__).resolve().parent.parent
members = tomllib.loads((root / "Cargo.toml").read_text())["workspace"]["members"]
names = {tomllib.loads((root / m / "Cargo.toml").read_text())["package"]["name"] for m in members}


def build(selection):
    out = subprocess.run(["cargo", "build", "--release", "--locked", *selection], cwd=root,
                         capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"cargo build {' '.join(selection)} failed:\n{out.stderr}")
    return re.findall(r"^\s*Compiling (\S+) v", out.stderr, re.M)


build(["--workspace"])
rebuilt = {}
for member in sorted(names - {"workspace-hack"}):
    for selection in (["-p", member], ["--workspace"]):
        for crate in build(selection):
            if crate not in names:
                rebuilt.setdefault(crate, []).append(" ".join(selection))
if rebuilt:
    for crate, selections in sorted(rebuilt.items()):
        print(f"{crate}: recompiled by cargo build {', then '.join(selections)}")
    sys.exit(1)
print(f"{len(names) - 1} members built alone and the workspace between them: no dependency recompiled")
