#!/usr/bin/env python3
"""Where the gripper goes, per run and per block of env steps: the hover table.

For each run directory (its episodes.csv, plain or gzipped) and each block of --block env
steps (default 50k), over the policy's own episodes (no expert start: expert_steps = 0):
the mean closest approach of the grasp centre to the object (m), the share of episodes
that came within 5 cm, the share with a grasp (both pads on the object for at least one
step), grasp steps per episode, and the shares that succeeded, failed and timed out; then
the same over the run's last --last episodes (default 300). Prints Markdown; --csv FILE
also writes one row per run and block.

Usage: hover.py RUN_DIR [RUN_DIR ...] [--label DIR=NAME ...] [--block 50000] [--last 300] [--csv FILE]
Standard library only.
"""
import argparse
import csv
import gzip
import os
import sys


def episodes(run_dir):
    for name in ("episodes.csv", "episodes.csv.gz"):
        path = os.path.join(run_dir, name)
        if os.path.exists(path):
            opener = gzip.open if name.endswith(".gz") else open
            with opener(path, "rt", newline="") as f:
                return list(csv.DictReader(f))
    sys.exit(f"hover.py: {run_dir}: no episodes.csv or episodes.csv.gz")


def figures(rows):
    n = len(rows)
    if n == 0:
        return None
    closest = [float(r["closest_distance"]) for r in rows]
    grasp = [float(r["grasping"]) for r in rows]
    share = lambda flags: sum(flags) / n
    return {
        "episodes": n,
        "closest_m": sum(closest) / n,
        "within_5cm": share(c < 0.05 for c in closest),
        "grasp_episodes": share(g > 0 for g in grasp),
        "grasp_steps": sum(grasp) / n,
        "success": share(r["success"] == "1" for r in rows),
        "failure": share(r["failure"] == "1" for r in rows),
        "timeout": share(r["timeout"] == "1" for r in rows),
    }


COLUMNS = ["episodes", "closest_m", "within_5cm", "grasp_episodes", "grasp_steps", "success", "failure", "timeout"]


def fmt(k, v):
    if k == "episodes":
        return str(v)
    if k in ("closest_m", "grasp_steps"):
        return f"{v:.3f}"
    return f"{100 * v:.1f} %"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--label", action="append", default=[], help="DIR=NAME: the run's name in the tables")
    ap.add_argument("--block", type=int, default=50_000)
    ap.add_argument("--last", type=int, default=300)
    ap.add_argument("--csv")
    a = ap.parse_args()
    labels = dict(l.split("=", 1) for l in a.label)
    table = []
    print("| run | env steps | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    for run in a.runs:
        name = labels.get(run, os.path.basename(os.path.normpath(run)))
        rows = [r for r in episodes(run) if int(r["expert_steps"]) == 0]
        end = max((int(r["env_steps"]) for r in rows), default=0)
        starts = list(range(0, end, a.block))
        if len(starts) > 1 and end - starts[-1] < a.block // 2:
            starts.pop()  # a few episodes past the budget join the last block
        blocks = [(lo, lo + a.block) for lo in starts[:-1]] + [(starts[-1], end)] if starts else []
        spans = [(f"{lo // 1000}k-{hi // 1000}k", [r for r in rows if lo < int(r["env_steps"]) <= hi]) for lo, hi in blocks]
        spans.append((f"last {a.last}", rows[-a.last:]))
        for span, sel in spans:
            f = figures(sel)
            if f is None:
                continue
            print(f"| {name} | {span} | " + " | ".join(fmt(k, f[k]) for k in COLUMNS) + " |")
            table.append({"run": name, "span": span, **f})
    if a.csv:
        with open(a.csv, "w", newline="") as out:
            w = csv.DictWriter(out, fieldnames=["run", "span", *COLUMNS])
            w.writeheader()
            for row in table:
                w.writerow({k: (f"{v:.5f}" if isinstance(v, float) else v) for k, v in row.items()})


if __name__ == "__main__":
    main()
