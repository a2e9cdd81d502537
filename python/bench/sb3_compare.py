#!/usr/bin/env python3
"""Stable-Baselines3's SAC beside ours on the same work (docs/python.md): the same env
(ebe_ac's, bit for bit the Rust one), the same settings (configs/sb3/<task>-sac.toml: networks
[128, 128], batch 256, replay 1e6, lr 3e-4, tau 0.005, gamma 0.99, the temperature learned
towards -|A|, 50 gradient steps at every episode end, the same random warm-up), one thread
each, the sides interleaved seed by seed on the same machine. Per run: the final policy's
deterministic return (and success) on the same 50 held-out episodes (reset from seeds
10^6 + 1000 seed + i, played by this script for both sides: ours through `learner export`
and ebe_ac.load_policy), the periodic evaluations (every 10 episodes, on the same 10
episodes for both sides: those our learner evaluates on), the wall time of training.
Writes <out>/runs.csv, <out>/eval_curves.csv and <out>/<task>.png.

    py=/root/.cache/ebe-ac/torch-full-2.13.0/bin/python   # torch + stable-baselines3 + the ebe_ac wheel
    $py python/bench/sb3_compare.py --task pendulum --seeds 4,5,6 --steps 20000

Pick-and-Lift (the learnable profile's expert starts need to reach SB3's buffer too) is
not in this script yet.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

import ebe_ac

root = Path(__file__).resolve().parents[2]
TASKS = {"pendulum": ("ebe_ac/Pendulum-v0", root / "configs/sb3/pendulum-sac.toml")}
HELD_OUT = 50


def play(env, act, seeds):
    """Mean return and success rate of the deterministic policy `act` on episodes reset
    from `seeds`."""
    returns, wins = [], 0
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        total, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, info = env.step(act(obs))
            total += info["paper_reward"]
            done = terminated or truncated
        returns.append(total)
        wins += bool(info.get("success", False))
    return float(np.mean(returns)), wins / len(seeds)


class Evaluations(BaseCallback):
    """SB3's periodic evaluations, as ours: every 10 episodes, 10 deterministic episodes,
    the very episodes our learner evaluates on (`ebe_ac._native.eval_seed`)."""

    def __init__(self, task_id, seed):
        super().__init__()
        self.env = gym.make(task_id).unwrapped
        self.seeds = [ebe_ac._native.eval_seed(seed, i) for i in range(10)]
        self.episodes, self.points = 0, []

    def _on_step(self):
        for done in self.locals["dones"]:
            if done:
                self.episodes += 1
                if self.episodes % 10 == 0:
                    act = lambda o: self.model.predict(o, deterministic=True)[0]
                    self.points.append((self.num_timesteps, play(self.env, act, self.seeds)[0]))
        return True


def sb3_run(task_id, seed, steps):
    torch.set_num_threads(1)
    env = gym.make(task_id)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [128, 128]}, batch_size=256,
                buffer_size=1_000_000, learning_rate=3e-4, tau=0.005, gamma=0.99,
                ent_coef="auto", target_entropy="auto", train_freq=(1, "episode"),
                gradient_steps=50, learning_starts=200, seed=seed, device="cpu")
    evals = Evaluations(task_id, seed)
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=evals)
    wall = time.perf_counter() - start
    return (lambda o: model.predict(o, deterministic=True)[0]), wall, evals.points


def our_run(task, config, seed, steps, runs):
    run_id = f"{task}-sac-s{seed}"
    run_dir = runs / run_id
    if run_dir.exists():
        subprocess.run(["rm", "-rf", str(run_dir)], check=True)
    bin_ = root / "target/release/learner"
    out = subprocess.run([str(bin_), "train-local", "--config", str(config),
                          "--set", f"run.seed={seed}", "--set", f"train.total_env_steps={steps}",
                          "--set", f'train.runs_dir="{runs}"', "--run-id", run_id, "--json"],
                         check=True, capture_output=True, text=True)
    report = json.loads(out.stdout)
    export = run_dir / "policies.safetensors"
    subprocess.run([str(bin_), "export", "--checkpoint", str(run_dir / "checkpoint.safetensors"),
                    "--out", str(export)], check=True, capture_output=True)
    policies, _ = ebe_ac.load_policy(export)
    policy = next(iter(policies.values()))
    points = []
    with open(run_dir / "eval.csv") as f:
        for row in csv.DictReader(f):
            points.append((int(row["env_steps"]), float(row["mean_return"])))
    return policy.act, report["wall_seconds"], points


def first_at(points, threshold):
    return next((s for s, v in points if v >= threshold), None)


def chart(curves, task, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    for side, colour in (("ours", "tab:blue"), ("sb3", "tab:orange")):
        runs = [p for (s, _), p in curves.items() if s == side]
        grid = np.linspace(0, max(p[-1][0] for p in runs), 100)
        held = np.array([np.interp(grid, [x for x, _ in p], [y for _, y in p]) for p in runs])
        for line in held:
            ax.plot(grid, line, color=colour, lw=0.6, alpha=0.4)
        ax.plot(grid, held.mean(0), color=colour, lw=2,
                label={"ours": "ours (lab / learner)", "sb3": "Stable-Baselines3 SAC"}[side] + f" (n={len(runs)})")
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return per episode")
    ax.set_title(f"{task}: SAC, the same settings (mean, thin: each seed)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", choices=sorted(TASKS), default="pendulum")
    p.add_argument("--seeds", default="4,5,6")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--out", default=str(root / "docs/results/sb3"))
    a = p.parse_args()
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError:
        sys.exit(f"sb3_compare.py: --seeds: expected integers such as 4,5,6, got {a.seeds}")
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    task_id, config = TASKS[a.task]
    out, runs = Path(a.out), root / "runs/sb3"
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(task_id).unwrapped
    rows, curves = [], {}
    for seed in seeds:
        held = [1_000_000 + 1000 * seed + i for i in range(HELD_OUT)]
        for side in ("ours", "sb3"):
            if side == "ours":
                act, wall, points = our_run(a.task, config, seed, a.steps, runs)
            else:
                act, wall, points = sb3_run(task_id, seed, a.steps)
            ret, success = play(env, act, held)
            curves[(side, seed)] = points
            rows.append({"side": side, "task": a.task, "seed": seed, "env_steps": a.steps,
                         "held_out_success": "" if a.task == "pendulum" else success,
                         "env_steps_to_eval_0.5": "",
                         "wall_s": round(wall, 1), "held_out_return": round(ret, 1),
                         "env_steps_to_eval_return_-200": first_at(points, -200.0) or "never"})
            print(json.dumps(rows[-1]), flush=True)
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(out / "eval_curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["side", "task", "seed", "env_steps", "mean_return"])
        for (side, seed), points in sorted(curves.items()):
            w.writerows([side, a.task, seed, s, round(v, 2)] for s, v in points)
    chart(curves, a.task, out / f"{a.task}.png")


if __name__ == "__main__":
    main()
