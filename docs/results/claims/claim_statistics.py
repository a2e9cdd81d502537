#!/usr/bin/env python3
"""The statistics each claim of docs/claims.md is judged on, from runs.csv (one row per
finished run): per cell mean +- std over seeds (population) with the per-seed values, and
for "sooner" the per-seed comparison, a seed that never gets there counted as never. A
cell with fewer than 3 finished seeds is marked; a claim whose cells are not all in says
which are missing. Run from the repository root (deploy/claims.sh does, per variant):
    python3 docs/results/claims/claim_statistics.py levers > docs/results/claims/levers/claim_statistics.md
A second argument reads another runs.csv."""
import csv
import sys

SEEDS = (1, 2, 3)
NAMES = {
    "sac": "SAC", "sac_z": "SAC+z", "diayn": "DIAYN", "diayn_z": "DIAYN+z",
    "ebe_ac": "EBE-AC(0.1)", "ebe_ac_eps02": "EBE-AC(0.2)", "ebe_ac_diayn": "EBE-AC(0.2)+DIAYN",
    "ebe_ac_wz0": "EBE-AC(0.2) w_z = 0", "ebe_ac_multi_eps": "EBE-AC(multiple epsilon)",
}


def cells(variant, path):
    """{(task, method key): {seed: row}} of the variant's finished runs in `path`."""
    out = {}
    prefix = "" if variant == "levers" else "without-levers-"
    for row in csv.DictReader(open(path)):
        if row["variant"] != variant:
            continue
        task = row["task"]
        key = row["config"][len(prefix) + len(task) + 1:]
        out.setdefault((task, key), {})[int(row["seed"])] = row
    return out


def mean_std(xs):
    m = sum(xs) / len(xs)
    return m, (sum((x - m) ** 2 for x in xs) / len(xs)) ** 0.5


def steps(v):
    return "never" if v is None else f"{v / 1000:.0f}k"


def to_mark(cell, column):
    """Env steps to a mark per seed (None: never)."""
    return {s: (int(r[column]) if r[column] else None) for s, r in cell.items()}


def mark_line(cell, column):
    per = to_mark(cell, column)
    reached = [v for v in per.values() if v is not None]
    seeds = ", ".join(steps(per.get(s)) if s in per else "-" for s in SEEDS)
    if not reached:
        return f"never, 0 of {len(per)} ({seeds})"
    m, sd = mean_std(reached)
    return f"{m / 1000:.0f}k +- {sd / 1000:.0f}k, {len(reached)} of {len(per)} ({seeds})"


def value_line(cell, column, digits):
    per = {s: float(r[column]) for s, r in cell.items()}
    m, sd = mean_std(list(per.values()))
    seeds = ", ".join(f"{per[s]:.{digits}f}" if s in per else "-" for s in SEEDS)
    return f"{m:.{digits}f} +- {sd:.{digits}f} ({seeds})"


def sooner(a, b, column):
    """Of the seeds both cells have finished: on how many a reaches the mark before b,
    after b, and neither does."""
    pa, pb = to_mark(a, column), to_mark(b, column)
    both = sorted(set(pa) & set(pb))

    def at(v):
        return float("inf") if v is None else v

    first = [s for s in both if at(pa[s]) < at(pb[s])]
    later = [s for s in both if at(pa[s]) > at(pb[s])]
    neither = [s for s in both if pa[s] is None and pb[s] is None]
    text = f"sooner on {len(first)}, later on {len(later)}"
    return text + (f", neither gets there on {len(neither)}" if neither else "") + f" of {len(both)} seed{'' if len(both) == 1 else 's'}"


class Report:
    def __init__(self, variant, path):
        self.cells = cells(variant, path)

    def name(self, task, key):
        n = len(self.cells.get((task, key), {}))
        return NAMES[key] + ("" if n == 3 else f" [{n} of 3 seeds]")

    def missing(self, task, keys):
        return [NAMES[k] for k in keys if len(self.cells.get((task, k), {})) < 3]

    def table(self, task, keys, columns):
        """A row per cell that has runs: the columns' statistics."""
        if not any(self.cells.get((task, k)) for k in keys):
            return
        print("| cell | " + " | ".join(title for title, _, _ in columns) + " |")
        print("|---|" + "---|" * len(columns))
        for k in keys:
            cell = self.cells.get((task, k))
            if not cell:
                continue
            values = [mark_line(cell, col) if digits is None else value_line(cell, col, digits)
                      for _, col, digits in columns]
            print(f"| {self.name(task, k)} | " + " | ".join(values) + " |")
        print()

    def pairs(self, task, firsts, seconds, column, what):
        """'A against B: sooner on n, later on m of k seeds' for each pair that has runs."""
        lines = [f"- {NAMES[a]} against {NAMES[b]}, {what}: {sooner(self.cells[(task, a)], self.cells[(task, b)], column)}"
                 for a in firsts for b in seconds if self.cells.get((task, a)) and self.cells.get((task, b))]
        if lines:
            print("\n".join(lines) + "\n")

    def claim(self, title, task, keys):
        print(f"## {title}\n")
        gone = self.missing(task, keys)
        if gone:
            print(f"Not all in: {', '.join(gone)} (fewer than 3 finished seeds).\n")


SUCCESS = [("held-out success", "heldout_success", 2), ("env steps to eval success >= 0.5", "steps_to_half_success", None),
           ("success AUC", "success_auc", 2)]
TERMS = [("reaching / step", "reaching_per_step_last10", 3), ("grasping / step", "grasping_per_step_last10", 3),
         ("moving / step", "moving_per_step_last10", 3), ("closest approach, m", "closest_distance_last10", 3)]
LIFT, DRAG = "pick-and-lift", "pick-and-drag"


def main():
    variant = sys.argv[1] if len(sys.argv) > 1 else "levers"
    path = sys.argv[2] if len(sys.argv) > 2 else "docs/results/claims/runs.csv"
    if variant not in ("levers", "without-levers"):
        print(f"claim_statistics.py: the variant: expected levers or without-levers, got {variant}", file=sys.stderr)
        sys.exit(2)
    try:
        r = Report(variant, path)
    except (OSError, KeyError, ValueError) as e:
        print(f"claim_statistics.py: {path}: expected the claims' runs.csv ({e!r})", file=sys.stderr)
        sys.exit(2)
    print(f"# Claim statistics, {variant}\n")
    print("Written by docs/results/claims/claim_statistics.py from runs.csv: mean +- std over "
          "the seeds (population), per seed (s1, s2, s3) in brackets; env steps to a mark over "
          "the seeds that reach it, \"never\" for the others.\n")
    c1 = ["ebe_ac", "ebe_ac_diayn", "sac", "diayn"]
    r.claim("C1: EBE-AC(0.1), EBE-AC(0.2)+DIAYN sooner than SAC, DIAYN (Pick-and-Lift)", LIFT, c1)
    r.table(LIFT, c1, SUCCESS)
    r.pairs(LIFT, ["ebe_ac", "ebe_ac_diayn"], ["sac", "diayn"], "steps_to_half_success", "to eval success >= 0.5")
    r.claim("C2: SAC holds the cube without lifting it (Pick-and-Lift)", LIFT, ["sac"])
    r.table(LIFT, ["sac"], SUCCESS + TERMS)
    lift = list(NAMES)
    r.claim("C3: every method reaches the cube", LIFT, lift)
    r.table(LIFT, lift, TERMS)
    r.table(DRAG, ["sac", "diayn", "ebe_ac", "ebe_ac_diayn"], TERMS)
    c4 = ["sac_z", "diayn_z", "sac", "diayn", "ebe_ac", "ebe_ac_diayn"]
    r.claim("C4: SAC+z, DIAYN+z sooner than SAC, DIAYN, later than EBE-AC(0.1), EBE-AC(0.2)+DIAYN", LIFT, c4)
    r.table(LIFT, c4, SUCCESS)
    r.pairs(LIFT, ["sac_z"], ["sac"], "steps_to_half_success", "to eval success >= 0.5")
    r.pairs(LIFT, ["diayn_z"], ["diayn"], "steps_to_half_success", "to eval success >= 0.5")
    r.pairs(LIFT, ["ebe_ac", "ebe_ac_diayn"], ["sac_z", "diayn_z"], "steps_to_half_success",
            "to eval success >= 0.5")
    c5 = ["ebe_ac_eps02", "ebe_ac_wz0"]
    r.claim("C5: EBE-AC(0.2) with w_z = 0 worse than with w_z learned", LIFT, c5)
    r.table(LIFT, c5, SUCCESS + TERMS)
    r.pairs(LIFT, ["ebe_ac_eps02"], ["ebe_ac_wz0"], "steps_to_half_success", "to eval success >= 0.5")
    c6 = ["ebe_ac", "ebe_ac_eps02", "ebe_ac_diayn", "ebe_ac_multi_eps"]
    r.claim("C6: epsilon 0.1 (EBE-AC) and 0.2 (+DIAYN) best, multiple epsilon not better", LIFT, c6)
    r.table(LIFT, c6, SUCCESS)
    r.pairs(LIFT, ["ebe_ac", "ebe_ac_diayn"], ["ebe_ac_eps02", "ebe_ac_multi_eps"], "steps_to_half_success",
            "to eval success >= 0.5")
    r.claim("C7: EBE-AC(0.2)+DIAYN has the lowest variance over seeds, above all in grasping", LIFT, lift)
    r.table(LIFT, lift, [("grasping / step", "grasping_per_step_last10", 3)] + SUCCESS[1:]
            + [("paper return, last 10 %", "paper_return_last10", 1)])
    c8 = ["ebe_ac", "ebe_ac_diayn", "sac", "diayn"]
    r.claim("C8: Pick-and-Drag ranges: EBE-AC sooner to range 2; SAC never range 3; "
            "EBE-AC(0.1), EBE-AC(0.2)+DIAYN sooner to range 3 and more success than DIAYN", DRAG, c8)
    r.table(DRAG, c8, [("env steps to range 2", "steps_to_range2", None), ("env steps to range 3", "steps_to_range3", None)]
            + SUCCESS)
    r.pairs(DRAG, ["ebe_ac", "ebe_ac_diayn"], ["sac", "diayn"], "steps_to_range2", "to range 2")
    r.pairs(DRAG, ["ebe_ac", "ebe_ac_diayn"], ["diayn"], "steps_to_range3", "to range 3")


if __name__ == "__main__":
    main()
