#!/usr/bin/env python3
"""The difficulty dial's tables, from the sweeps' results.csv and each run's CSVs.

Writes OUT/runs.csv, one row per finished run:
  task,regime,method,seed,env_steps,held_out_success,env_steps_to_eval_0.5,
  closest_approach,pi_z_share,pi_z_eval_success_best,policy_success_last10,success_auc
(closest approach and policy success over the policy's own episodes of the last 10 % of
env steps; pi_z_share the share of all env steps pi_z acted; pi_z_eval_success_best the
best of pi_z's own periodic evaluations, empty for methods without pi_z) and OUT/runs.md,
a regime x method table of held-out success (mean +- population std over seeds, then
per seed) and env steps to eval success >= 0.5, and OUT/runs.svg, the same held-out
success as a coloured regime x method grid (white 0 to green 1; the seeds in each cell).

Usage: dial_table.py RUNS_ROOT OUT   (RUNS_ROOT/<regime>/results.csv and run dirs)
Standard library only.
"""
import csv
import gzip
import os
import statistics
import sys

NAMES = {"sac": "SAC", "sac_z": "SAC+z", "ebe_ac(0.1)": "EBE-AC(0.1)", "ebe_ac_diayn(0.2)": "EBE-AC(0.2)+DIAYN",
         "diayn": "DIAYN"}
REGIMES = ["cartesian-no-expert", "cartesian-expert-0.05", "joint-velocity-expert"]


def rows(path):
    for name in (path, path + ".gz"):
        if os.path.exists(name):
            opener = gzip.open if name.endswith(".gz") else open
            with opener(name, "rt", newline="") as f:
                return list(csv.DictReader(f))
    return []


def run_figures(run_dir):
    episodes = rows(os.path.join(run_dir, "episodes.csv"))
    steps = sum(int(r["length"]) for r in episodes)
    pi_z = sum(int(r["heuristic_steps"]) for r in episodes)
    evals = rows(os.path.join(run_dir, "eval.csv"))
    z = [float(r["success_rate_z"]) for r in evals if r.get("success_rate_z")]
    return {
        "pi_z_share": f"{pi_z / steps:.4f}" if steps else "",
        "pi_z_eval_success_best": f"{max(z):.2f}" if z else "",
    }


METHODS = ["SAC", "SAC+z", "EBE-AC(0.1)", "EBE-AC(0.2)+DIAYN", "DIAYN"]


def svg_grid(cells):
    """The regime x method grid of held-out success as SVG text: each cell's mean +- std
    over its seeds, coloured from white (0) to green (1); empty cells say "not run"."""
    cw, ch, left, top = 150, 56, 190, 60
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{left + cw * len(METHODS) + 10}" '
           f'height="{top + ch * len(REGIMES) + 30}" font-family="DejaVu Sans, Arial, sans-serif" font-size="13">',
           f'<rect width="100%" height="100%" fill="white"/>',
           f'<text x="10" y="22" font-size="15" font-weight="bold">Difficulty dial, Pick-and-Lift: held-out success (50 episodes), mean +- std over seeds</text>']
    for j, m in enumerate(METHODS):
        out.append(f'<text x="{left + cw * j + cw / 2}" y="{top - 8}" text-anchor="middle">{m}</text>')
    for i, regime in enumerate(REGIMES):
        y = top + ch * i
        out.append(f'<text x="10" y="{y + ch / 2 + 4}">{regime}</text>')
        for j, m in enumerate(METHODS):
            x = left + cw * j
            runs = cells.get((regime, m), [])
            if runs:
                s = [float(t["held_out_success"]) for t in runs]
                mean = statistics.mean(s)
                fill = f"rgb({int(255 - 200 * mean)},{int(255 - 60 * mean)},{int(255 - 200 * mean)})"
                label = f"{mean:.2f} +- {statistics.pstdev(s):.2f}"
                seeds = ", ".join(f"s{t['seed']} {float(t['held_out_success']):.2f}" for t in runs)
            else:
                fill, label, seeds = "#f2f2f2", "not run", ""
            out.append(f'<rect x="{x}" y="{y}" width="{cw - 4}" height="{ch - 4}" fill="{fill}" stroke="#999"/>')
            out.append(f'<text x="{x + cw / 2 - 2}" y="{y + 22}" text-anchor="middle" font-weight="bold">{label}</text>')
            out.append(f'<text x="{x + cw / 2 - 2}" y="{y + 40}" text-anchor="middle" font-size="11">{seeds}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main():
    root, out = sys.argv[1], sys.argv[2]
    table = []
    for regime in REGIMES:
        for r in rows(os.path.join(root, regime, "results.csv")):
            run_dir = os.path.join(root, regime, f"{r['config']}-s{r['seed']}")
            table.append({
                "task": r["task"], "regime": regime, "method": NAMES.get(r["method"], r["method"]),
                "seed": r["seed"], "env_steps": r["env_steps"], "held_out_success": r["heldout_success"],
                "env_steps_to_eval_0.5": r["steps_to_half_success"], "closest_approach": r["closest_distance_last10"],
                **run_figures(run_dir), "success_auc": r["success_auc"],
            })
    columns = ["task", "regime", "method", "seed", "env_steps", "held_out_success", "env_steps_to_eval_0.5",
               "closest_approach", "pi_z_share", "pi_z_eval_success_best", "success_auc"]
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "runs.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(table)
    lines = ["| regime | method | runs | held-out success, mean +- std | per seed | env steps to eval success >= 0.5 |",
             "|---|---|---|---|---|---|"]
    cells = {}
    for t in table:
        cells.setdefault((t["regime"], t["method"]), []).append(t)
    for (regime, method), runs in cells.items():
        s = [float(t["held_out_success"]) for t in runs]
        reached = [float(t["env_steps_to_eval_0.5"]) for t in runs if t["env_steps_to_eval_0.5"]]
        steps = f"{statistics.mean(reached) / 1000:.0f}k ({len(reached)} of {len(runs)})" if reached else f"never (0 of {len(runs)})"
        per_seed = ", ".join(f"s{t['seed']}: {float(t['held_out_success']):.2f}" for t in runs)
        lines.append(f"| {regime} | {method} | {len(runs)} | {statistics.mean(s):.2f} +- {statistics.pstdev(s):.2f} | {per_seed} | {steps} |")
    with open(os.path.join(out, "runs.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out, "runs.svg"), "w") as f:
        f.write(svg_grid(cells))
    print(f"[exploration] {out}/runs.csv: {len(table)} runs", file=sys.stderr)


if __name__ == "__main__":
    main()
