#!/usr/bin/env python3
"""How often a Pick-and-Lift training episode ends in a failure, by how close the gripper
came to the cube: the 27 runs without the levers, their episodes in the last 10 % of env
steps. Reads the committed episodes.csv.gz files; run from the repository root:
    python3 docs/results/claims/failure_by_approach.py"""
import csv
import glob
import gzip

RUNS = sorted(glob.glob("docs/results/claims/runs/without-levers-pick-and-lift-*/episodes.csv.gz")) + sorted(
    glob.glob("docs/results/learnable/runs/without-levers-pick-and-lift-sac-s*/episodes.csv.gz")
)
BANDS = [(0.0, 0.05), (0.05, 0.08), (0.08, 0.10), (0.10, float("inf"))]

counts = {b: [0, 0, 0] for b in BANDS}  # episodes, failures, steps
for path in RUNS:
    episodes = list(csv.DictReader(gzip.open(path, "rt")))
    end = int(episodes[-1]["env_steps"])
    for e in episodes:
        if int(e["env_steps"]) <= 0.9 * end:
            continue
        closest = float(e["closest_distance"])
        band = next(b for b in BANDS if b[0] <= closest < b[1])
        counts[band][0] += 1
        counts[band][1] += e["failure"] == "1"
        counts[band][2] += int(e["length"])
print(f"{len(RUNS)} runs, episodes of the last 10 % of each")
print("| closest approach (m) | episodes | ending in a failure | mean length |")
print("|---|---|---|---|")
for (lo, hi), (n, failed, steps) in counts.items():
    span = f">= {lo:.2f}" if hi == float("inf") else f"{lo:.2f}-{hi:.2f}"
    print(f"| {span} | {n:,} | {failed:,} ({100 * failed / n:.1f} %) | {steps / n:.1f} |")
