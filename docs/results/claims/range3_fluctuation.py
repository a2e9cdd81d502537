#!/usr/bin/env python3
"""C8's Range 3 part (appendix E: "In Range 3, EBE-AC methods have lower variances than
DIAYN [...] The fluctuations in Range 3 are caused by task failures"): for each committed
Pick-and-Drag run with the levers, over the policy's own episodes (no expert start) from
the first episode where the 100-episode mean paper return is > 0 on, the standard
deviation of that 100-episode mean (sampled every 10 episodes), and the share of those
episodes that end in a failure. Writes range3_fluctuation.md beside this script.

    python3 docs/results/claims/range3_fluctuation.py
"""
import csv
import gzip
import statistics
from pathlib import Path

here = Path(__file__).resolve().parent
rows = []
for d in sorted((here / "runs").glob("pick-and-drag-*-s*")):
    with gzip.open(d / "episodes.csv.gz", "rt") as f:
        own = [r for r in csv.DictReader(f) if float(r.get("expert_steps") or 0) == 0]
    ret = [float(r["paper_return"]) for r in own]
    entry = next((i for i in range(100, len(ret)) if sum(ret[i - 100:i]) / 100 > 0), None)
    method, seed = d.name[len("pick-and-drag-"):].rsplit("-s", 1)
    if entry is None:
        rows.append((method, seed, None, None, None))
        continue
    means = [sum(ret[i - 100:i]) / 100 for i in range(entry, len(ret), 10)]
    failures = sum(r["failure"] == "1" for r in own[entry:]) / len(own[entry:])
    rows.append((method, seed, float(own[entry]["env_steps"]), statistics.pstdev(means), failures))

out = ["| method | seed | in range 3 from (env steps) | std of the 100-episode mean return there | episodes ending in a failure there |",
       "|---|---|---|---|---|"]
for method, seed, at, sd, fail in rows:
    if at is None:
        out.append(f"| {method} | {seed} | never | - | - |")
    else:
        out.append(f"| {method} | {seed} | {at:.0f} | {sd:.1f} | {100 * fail:.1f} % |")
(here / "range3_fluctuation.md").write_text("\n".join(out) + "\n")
print("\n".join(out))
