#!/usr/bin/env python3
"""Env steps per second through Python against the Rust env alone (`actor bench-env`), in
the same run, on one core: random actions, episodes reset as they end.

    $(deploy/python.sh | tail -n 1) python/bench/env_speed.py [--steps N] [--repeat R] [--json]

Prints, per task, the medians of R interleaved repetitions and their ratio (goal >= 0.8)."""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import ebe_ac  # noqa: F401  (registers the environments)

root = Path(__file__).resolve().parents[2]
# Where cargo put the binaries (deploy/bootstrap.sh honours CARGO_TARGET_DIR).
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))


def python_rate(task_id, steps):
    env = gym.make(task_id).unwrapped
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    env.reset(seed=1)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def rust_rate(task, steps):
    out = subprocess.run([str(TARGET / "release/actor"), "bench-env", "--task", task,
                          "--steps", str(steps), "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["steps_per_s"]


def cpu():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    if a.steps < 1 or a.repeat < 1:
        sys.exit("env_speed.py: --steps and --repeat: expected integers >= 1")
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    report = {"cpu": cpu(), "steps": a.steps, "repeat": a.repeat, "tasks": {}}
    for task, task_id in [("pick-and-lift", "ebe_ac/PickAndLift-v0"),
                          ("pick-and-drag", "ebe_ac/PickAndDrag-v0")]:
        py, rs = [], []
        for _ in range(a.repeat):
            rs.append(rust_rate(task, a.steps))
            py.append(python_rate(task_id, a.steps))
        m_py, m_rs = statistics.median(py), statistics.median(rs)
        report["tasks"][task] = {"python_steps_per_s": m_py, "rust_steps_per_s": m_rs,
                                 "ratio": m_py / m_rs}
    if a.json:
        print(json.dumps(report))
    else:
        for task, r in report["tasks"].items():
            print(f"{task}: Python {r['python_steps_per_s']:.0f} steps/s, Rust {r['rust_steps_per_s']:.0f}, ratio {r['ratio']:.2f} ({report['cpu']})")


if __name__ == "__main__":
    main()
