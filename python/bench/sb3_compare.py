#!/usr/bin/env python3
"""Stable-Baselines3's SAC beside ours on the same work (docs/python.md): the same env
(ebe_ac's, bit for bit the Rust one) and the same settings, read from our config of the
task (`learner check`): networks, batch, replay, lr, tau, gamma, the temperature learned
towards -|A| from 1, the gradient steps at every episode end, the random warm-up, when
training starts, whether a time-out is terminal, and the curriculum's expert starts. One
thread each. Per run: the final policy's deterministic return and success on the same 50
held-out episodes as `lab sweep` (`learner eval`'s: reset from eval_seed(1000 + seed, i),
the task's own rules, the paper's reward), played by this script for both sides (ours
through `learner export` and ebe_ac.load_policy); the periodic evaluations (every
`train.eval_every` episodes on the same `train.eval_episodes` episodes for both sides:
those our learner evaluates on); the wall time of training.

Each finished run is kept as <out>/runs/<task>-<side>-s<seed>.json (its row and its
evaluations), so that runs can be split over processes and cores (--side, --seeds, --cpu);
every call then rewrites <out>/runs.csv and <out>/eval_curves.csv (this task's rows from
the kept runs, the other tasks' rows kept) and <out>/<task>.png. Training runs go to
runs/sb3/. deploy/sb3.sh sets up and runs it.

    deploy/sb3.sh --task pendulum --seeds 4,5,6 --steps 20000
    deploy/sb3.sh --task pick-and-lift --seeds 4 --steps 500000 --side sb3 --cpu 1
"""
import argparse
import csv
import json
import os
import struct
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

import ebe_ac

root = Path(__file__).resolve().parents[2]
# Where cargo put the binaries (deploy/bootstrap.sh honours CARGO_TARGET_DIR).
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))
TASKS = {
    "pendulum": ("ebe_ac/Pendulum-v0", root / "configs/sb3/pendulum-sac.toml"),
    "pick-and-lift": ("ebe_ac/PickAndLift-v0", root / "configs/learnable/pick-and-lift/sac.toml"),
}
HELD_OUT = 50
# lab sweep's held-out episodes: those of master seed 1000 + the run's seed.
HELD_OUT_MASTER = 1000


def fail(message):
    """Bad input: the message on stderr, exit 2, nothing written."""
    print(f"sb3_compare.py: {message}", file=sys.stderr)
    sys.exit(2)


def resolved(learner, config, seed):
    """Our config of the run, resolved by `learner check` (bases and defaults included)."""
    out = subprocess.run([str(learner), "check", "--config",
                          str(config), "--set", f"run.seed={seed}"],
                         check=True, capture_output=True, text=True)
    return tomllib.loads(out.stdout)


def eval_env(task_id, config):
    """An env with the run's simulation and action space under the task's own rules."""
    return gym.make(task_id, config=str(config), task_rules=True).unwrapped


def play(env, act, seeds):
    """Mean paper return and success rate of the deterministic policy `act` on episodes
    reset from `seeds`."""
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
    """SB3's periodic evaluations, as ours: every `every` episodes, `episodes`
    deterministic episodes, the very ones our learner evaluates on
    (`ebe_ac._native.eval_seed`), each written to `progress` as it comes. Stops training
    at the first episode end after `wall_limit` seconds (None: never)."""

    def __init__(self, env, seed, every, episodes, progress, wall_limit):
        super().__init__()
        self.env, self.every, self.progress, self.wall_limit = env, every, progress, wall_limit
        self.seeds = [ebe_ac._native.eval_seed(seed, i) for i in range(episodes)]
        self.episodes, self.points = 0, []
        self.start = time.perf_counter()

    def _on_step(self):
        go_on = True
        for done in self.locals["dones"]:
            if done:
                self.episodes += 1
                if self.episodes % self.every == 0:
                    act = lambda o: self.model.predict(o, deterministic=True)[0]
                    ret, success = play(self.env, act, self.seeds)
                    wall = round(time.perf_counter() - self.start, 1)
                    self.points.append((self.num_timesteps, ret, success, wall))
                    self.progress.write_text(json.dumps({
                        "env_steps": self.num_timesteps, "episodes": self.episodes,
                        "wall_s": wall, "eval_return": ret, "eval_success": success}))
                if self.wall_limit is not None and time.perf_counter() - self.start > self.wall_limit:
                    go_on = False
        return go_on


class ExpertStarts(gym.Wrapper):
    """The curriculum's expert starts for SB3, drawn as our actor draws them: a
    training episode starts, with probability `share`, with 1 to `max_steps` (uniform)
    steps of the scripted expert. From a generator of its own, so the same share and
    lengths, not the same episodes."""

    def __init__(self, env, share, max_steps, seed):
        super().__init__(env)
        self.share, self.max_steps = share, max_steps
        self.draw = np.random.default_rng(seed)
        self.left = 0

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.left = 0
        if self.share > 0 and self.draw.random() < self.share:
            self.left = int(self.draw.integers(1, self.max_steps + 1))
        return out

    def take(self):
        """The expert's action while the episode's expert steps last, else None."""
        if self.left == 0:
            return None
        self.left -= 1
        return self.env.unwrapped.expert_action()


class OurSAC(SAC):
    """SB3's SAC acting as our actor does: the expert at the start of an expert-start
    episode (its transitions go into the buffer as ours go into our replay), uniform
    noise for the first `random_steps` env steps, else the policy. SB3 alone would act
    uniformly until training starts (`learning_starts`); ours separates the two."""

    def __init__(self, *args, expert_starts, random_steps, **kwargs):
        super().__init__(*args, **kwargs)
        self.expert_starts, self.random_steps = expert_starts, random_steps

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        expert = self.expert_starts.take()
        if expert is not None:
            action = np.clip(expert, -1.0, 1.0)[None, :]
            return action, action
        return super()._sample_action(self.random_steps, action_noise, n_envs)


def sb3_run(task, task_id, config, cfg, seed, steps, progress, wall_limit):
    """SB3's run; its env steps (fewer than `steps` when `wall_limit` stopped it), the
    deterministic policy, the wall time and the periodic evaluations."""
    torch.set_num_threads(1)
    algo, net, cur = cfg["algo"], cfg["network"], cfg["curriculum"]
    if net["actor_hidden"] != net["critic_hidden"]:
        fail(f"{config}: SB3's net_arch takes one size for actor and critic, "
                 f"got {net['actor_hidden']} and {net['critic_hidden']}")
    if not isinstance(cur["expert_start_share"], (int, float)):
        fail(f"{config}: curriculum.expert_start_share: expected a constant "
                 f"share for SB3's expert starts, got the schedule {cur['expert_start_share']}")
    env = ExpertStarts(gym.make(task_id, config=str(config)), cur["expert_start_share"],
                       cur["expert_start_max_steps"], seed)
    # A time-out is terminal with the time feature (a finite-horizon task), as ours.
    terminal_time_out = cfg["env"]["time_feature"]
    model = OurSAC("MlpPolicy", env, policy_kwargs={"net_arch": net["actor_hidden"]},
                   batch_size=algo["batch_size"], buffer_size=cfg["replay"]["capacity"],
                   learning_rate=algo["lr"], tau=algo["tau"], gamma=algo["gamma"],
                   ent_coef="auto", target_entropy="auto", train_freq=(1, "episode"),
                   gradient_steps=algo["gradient_steps"], learning_starts=algo["min_replay"],
                   replay_buffer_kwargs={"handle_timeout_termination": not terminal_time_out},
                   seed=seed, device="cpu", expert_starts=env,
                   random_steps=algo["random_steps"])
    evals = Evaluations(eval_env(task_id, config), seed, cfg["train"]["eval_every"],
                        cfg["train"]["eval_episodes"], progress, wall_limit)
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=evals)
    wall = time.perf_counter() - start
    act = lambda o: model.predict(o, deterministic=True)[0]
    return model.num_timesteps, act, wall, evals.points


def our_run(task, config, seed, steps, runs, learner):
    run_id = f"{task}-sac-s{seed}"
    run_dir = runs / run_id
    if run_dir.exists():
        subprocess.run(["rm", "-rf", str(run_dir)], check=True)
    out = subprocess.run([str(learner), "train-local", "--config", str(config),
                          "--set", f"run.seed={seed}", "--set", f"train.total_env_steps={steps}",
                          "--set", f'train.runs_dir="{runs}"', "--run-id", run_id, "--json"],
                         check=True, capture_output=True, text=True)
    report = json.loads(out.stdout)
    export = run_dir / "policies.safetensors"
    subprocess.run([str(learner), "export", "--checkpoint", str(run_dir / "checkpoint.safetensors"),
                    "--out", str(export)], check=True, capture_output=True)
    policies, _ = ebe_ac.load_policy(export)
    policy = next(iter(policies.values()))
    # Each evaluation with the wall time the run had taken to it (its TensorBoard clock).
    walls = tensorboard_walls(run_dir / "tb")
    points = []
    with open(run_dir / "eval.csv") as f:
        for row in csv.DictReader(f):
            at = int(row["env_steps"])
            wall = next((round(w, 1) for s, w in walls if s >= at), None)
            points.append((at, float(row["mean_return"]), float(row["success_rate"]), wall))
    return steps, policy.act, report["wall_seconds"], points


def varint(data, i):
    value, shift = 0, 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def tensorboard_walls(tb_dir):
    """(env steps, seconds since the first event) of every event our learner's TensorBoard
    file holds (its step is the env step count): records are length-prefixed Event
    protobufs with wall_time (field 1, a double) and step (field 2, a varint)."""
    points = []
    for path in sorted(Path(tb_dir).glob("events.out.tfevents.*")):
        data, i = path.read_bytes(), 0
        while i + 12 <= len(data):
            (length,) = struct.unpack_from("<Q", data, i)
            record, i = data[i + 12:i + 12 + length], i + 12 + length + 4
            j, wall, step = 0, None, None
            while j < len(record):
                field, kind = record[j] >> 3, record[j] & 7
                j += 1
                if kind == 1:
                    if field == 1:
                        (wall,) = struct.unpack_from("<d", record, j)
                    j += 8
                elif kind == 0:
                    value, j = varint(record, j)
                    if field == 2:
                        step = value
                elif kind == 2:
                    size, j = varint(record, j)
                    j += size
                else:
                    break
            if wall is not None:
                points.append((step, wall))
    if not points:
        return []
    start = points[0][1]
    return [(step, wall - start) for step, wall in points if step is not None]


def first_at(points, index, threshold):
    return next((p[0] for p in points if p[index] >= threshold), "never")


def cpu_name(learner):
    """The CPU as our binaries report it in every run (`learner info`: kernels.cpu_model)."""
    out = subprocess.run([str(learner), "info", "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["kernels"]["cpu_model"]


def chart(kept, task, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    index, label = (1, "evaluation return per episode") if task == "pendulum" else \
        (2, "evaluation success rate (10 episodes)")
    fig, ax = plt.subplots(figsize=(7, 4))
    for side, colour in (("ours", "tab:blue"), ("sb3", "tab:orange")):
        runs = [k["points"] for k in kept if k["row"]["side"] == side and k["points"]]
        if not runs:
            continue
        grid = np.linspace(0, min(p[-1][0] for p in runs), 100)
        held = np.array([np.interp(grid, [q[0] for q in p], [q[index] for q in p]) for p in runs])
        for line in held:
            ax.plot(grid, line, color=colour, lw=0.6, alpha=0.4)
        ax.plot(grid, held.mean(0), color=colour, lw=2,
                label={"ours": "ours (learner)", "sb3": "Stable-Baselines3 SAC"}[side] + f" (n={len(runs)})")
    ax.set_xlabel("env steps")
    ax.set_ylabel(label)
    ax.set_title(f"{task}: SAC, the same settings (mean, thin: each seed)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def tables(task, out):
    """Rewrites out/runs.csv and out/eval_curves.csv: this task's rows from the runs kept
    in out/runs/, the other tasks' rows as they were; and out/<task>.png."""
    kept = [json.loads(p.read_text()) for p in sorted((out / "runs").glob(f"{task}-*-s*.json"))]
    kept.sort(key=lambda k: (k["row"]["seed"], k["row"]["side"]))
    if not kept:
        return
    rows = [dict(k["row"]) for k in kept]
    # Ours over the same work as an SB3 run that a wall limit stopped: the wall time our
    # run had taken at its first evaluation at or past the env steps SB3 reached.
    reached = {r["seed"]: r["env_steps"] for r in rows if r["side"] == "sb3"}
    for k, r in zip(kept, rows):
        r["wall_s_to_sb3_env_steps"] = ""
        if r["side"] == "ours" and reached.get(r["seed"], r["env_steps"]) < r["env_steps"]:
            r["wall_s_to_sb3_env_steps"] = next(
                (p[3] for p in k["points"] if p[0] >= reached[r["seed"]]), "")
    fields = list(rows[0])

    def others(name):
        path = out / name
        if not path.exists():
            return []
        with open(path) as f:
            return [r for r in csv.DictReader(f) if r["task"] != task]

    previous = others("runs.csv")
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, restval="")
        w.writeheader()
        w.writerows(previous + rows)
    previous = others("eval_curves.csv")
    with open(out / "eval_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["side", "task", "seed", "env_steps", "mean_return",
                                          "success_rate", "wall_s"], restval="")
        w.writeheader()
        w.writerows(previous)
        for k in kept:
            r = k["row"]
            w.writerows({"side": r["side"], "task": task, "seed": r["seed"], "env_steps": p[0],
                         "mean_return": round(p[1], 2), "success_rate": round(p[2], 2),
                         "wall_s": p[3] if len(p) > 3 and p[3] is not None else ""}
                        for p in k["points"])
    chart(kept, task, out / f"{task}.png")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", choices=sorted(TASKS), default="pendulum")
    p.add_argument("--seeds", default="4,5,6")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--side", choices=["both", "ours", "sb3"], default="both")
    p.add_argument("--sb3-wall-limit", type=float, metavar="MIN",
                   help="stop SB3's training at the first episode end after MIN minutes (its row then has the env steps it reached)")
    p.add_argument("--cpu", type=int, help="the core to run on (default: the first allowed)")
    p.add_argument("--learner", default=str(TARGET / "release/learner"),
                   help="our learner binary (e.g. a copy, while target/ is rebuilt)")
    p.add_argument("--out", default=str(root / "docs/results/sb3"))
    p.add_argument("--table-only", action="store_true", help="train nothing: the tables and chart of the kept runs")
    a = p.parse_args()
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError:
        fail(f"--seeds: expected integers such as 4,5,6, got {a.seeds}")
    allowed = os.sched_getaffinity(0)
    cpu = min(allowed) if a.cpu is None else a.cpu
    if cpu not in allowed:
        fail(f"--cpu: expected one of {sorted(allowed)}, got {cpu}")
    os.sched_setaffinity(0, {cpu})
    task_id, config = TASKS[a.task]
    out, runs = Path(a.out), root / "runs/sb3"
    (out / "runs").mkdir(parents=True, exist_ok=True)
    runs.mkdir(parents=True, exist_ok=True)
    sides = ["ours", "sb3"] if a.side == "both" else [a.side]
    for seed in [] if a.table_only else seeds:
        cfg = resolved(a.learner, config, seed)
        env = eval_env(task_id, config)
        held = [ebe_ac._native.eval_seed(HELD_OUT_MASTER + seed, i) for i in range(HELD_OUT)]
        for side in sides:
            if side == "ours":
                reached, act, wall, points = our_run(a.task, config, seed, a.steps, runs, a.learner)
            else:
                limit = None if a.sb3_wall_limit is None else 60 * a.sb3_wall_limit
                reached, act, wall, points = sb3_run(a.task, task_id, config, cfg, seed, a.steps,
                                                     runs / f"{a.task}-sb3-s{seed}.progress", limit)
            ret, success = play(env, act, held)
            row = {"side": side, "task": a.task, "seed": seed, "env_steps": reached,
                   "held_out_success": "" if a.task == "pendulum" else success,
                   "env_steps_to_eval_0.5": "" if a.task == "pendulum" else first_at(points, 2, 0.5),
                   "wall_s": round(wall, 1), "held_out_return": round(ret, 1),
                   "env_steps_to_eval_return_-200": first_at(points, 1, -200.0) if a.task == "pendulum" else "",
                   "cpu": cpu_name(a.learner)}
            (out / "runs" / f"{a.task}-{side}-s{seed}.json").write_text(
                json.dumps({"row": row, "points": points}))
            print(json.dumps(row), flush=True)
    tables(a.task, out)


if __name__ == "__main__":
    main()
