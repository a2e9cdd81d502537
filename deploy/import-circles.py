#!/usr/bin/env python3
"""Import circles between the files of the workspace's crates, from their `use` lines.

A file's module path follows from its place under `<crate>/src/` (`lib.rs` and `main.rs`
are the crate root, `a/mod.rs` is `a`); each `use crate::x::...`, `use super::...` and
`use <workspace crate>::x::...` line (and `crate::x::` paths in the code) names the module
file it reaches, the longest module path that exists. Prints every strongly connected
group of two or more files, one line each, and exits 1 if there is one. Tests
(`#[cfg(test)]` blocks, `tests/`) are left out: a test may reach back.
Usage: deploy/import-circles.py [WORKSPACE_ROOT]
"""
import os
import re
import sys

root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
crates = [d for d in sorted(os.listdir(root)) if os.path.isfile(os.path.join(root, d, "Cargo.toml")) and os.path.isdir(os.path.join(root, d, "src"))]

modules = {}  # (crate, path tuple) -> file
for crate in crates:
    src = os.path.join(root, crate, "src")
    for dirpath, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, f), src)[:-3].split(os.sep)
            if rel[-1] in ("lib", "main", "mod"):
                rel = rel[:-1]
            modules[(crate, tuple(rel))] = os.path.join(crate, "src", *os.path.relpath(os.path.join(dirpath, f), src).split(os.sep))

def resolve(crate, path):
    for n in range(len(path), -1, -1):
        if (crate, tuple(path[:n])) in modules:
            return (crate, tuple(path[:n]))
    return None

def expand(tree):
    """`a::{b, c::{d, e}}` -> ["a::b", "a::c::d", "a::c::e"]."""
    tree = tree.replace(" ", "").replace("\n", "")
    if "{" not in tree:
        return [tree]
    head, rest = tree.split("{", 1)
    inner = rest[: rest.rfind("}")]
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            parts.append(cur); cur = ""
            continue
        depth += (ch == "{") - (ch == "}")
        cur += ch
    parts.append(cur)
    return [x for p in parts if p for x in expand(head + p)]

edges = {m: set() for m in modules}
ref = re.compile(r"\b(crate|super|" + "|".join(map(re.escape, crates)) + r")((?:::\w+)+)")
for (crate, path), file in modules.items():
    text = open(os.path.join(root, file)).read()
    text = re.split(r"#\[cfg\(test\)\]\s*mod tests", text)[0]
    text = re.sub(r"//[^\n]*", "", text)
    here = list(path)
    uses = [x for tree in re.findall(r"\buse\s+([^;]+);", text) for x in expand(tree)]
    text = re.sub(r"\buse\s+[^;]+;", "", text) + "\n" + "\n".join(uses)
    for head, tail in ref.findall(text):
        parts = [p for p in tail.split("::") if p]
        if head == "crate":
            target = (crate, parts)
        elif head == "super":
            target = (crate, here[:-1] + parts)
        else:
            target = (head, parts)
        m = resolve(target[0], target[1])
        if m and m != (crate, path) and m[1] != ():
            edges[(crate, path)].add(m)

# Tarjan's strongly connected components.
index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
def visit(v):
    index[v] = low[v] = counter[0]; counter[0] += 1
    stack.append(v); on.add(v)
    for w in edges[v]:
        if w not in index:
            visit(w); low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        group = []
        while True:
            w = stack.pop(); on.discard(w); group.append(w)
            if w == v:
                break
        if len(group) > 1:
            out.append(sorted(modules[g] for g in group))
sys.setrecursionlimit(10000)
for v in sorted(edges):
    if v not in index:
        visit(v)
for g in out:
    print("circle: " + " <-> ".join(g))
print(f"{len(modules)} files in {len(crates)} crates: {len(out)} import circle(s)")
sys.exit(1 if out else 0)
