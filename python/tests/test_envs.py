#!/usr/bin/env python3
"""The Python environments against Gymnasium and against Rust (run by deploy/test.sh with
the venv of deploy/python.sh; the bit-for-bit comparison with the Rust env is
actor/tests/python.rs, which drives `rollout` below):
- `check_env` passes on the three environments;
- 20 scripted-expert episodes of Pick-and-Lift through Python succeed >= 90 %;
- our Pendulum equals Gymnasium's Pendulum-v1 (dynamics and reward) over 1,000 random
  steps, to 1e-5, from the same state at every step (the state goes through float32
  observations, so Gymnasium is set to ours each step rather than left to drift).
Exit 1 naming the first check that fails."""
import json
import sys
import warnings

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import ebe_ac


def checks():
    for name in ["ebe_ac/PickAndLift-v0", "ebe_ac/PickAndDrag-v0", "ebe_ac/Pendulum-v0"]:
        with warnings.catch_warnings():
            # Unbounded observation boxes are what they are: the state has no fixed range.
            warnings.filterwarnings("ignore", message=".*infinity.*")
            check_env(gym.make(name).unwrapped)
        print(f"{name}: check_env passed")

    env = gym.make("ebe_ac/PickAndLift-v0")
    wins = 0
    for episode in range(20):
        env.reset(seed=5000 + episode)
        while True:
            _, _, terminated, truncated, info = env.step(env.unwrapped.expert_action())
            if terminated or truncated:
                break
        wins += info["success"]
    assert wins >= 18, f"the expert succeeded in {wins} of 20 Pick-and-Lift episodes"
    print(f"Pick-and-Lift: the expert succeeded in {wins} of 20 episodes through Python")

    ours = gym.make("ebe_ac/Pendulum-v0").unwrapped
    theirs = gym.make("Pendulum-v1").unwrapped
    rng = np.random.default_rng(3)
    worst = 0.0
    steps = 0
    while steps < 1000:
        obs, _ = ours.reset(seed=int(rng.integers(1 << 30)))
        theirs.reset(seed=0)
        for _ in range(200):
            theirs.state = np.array([np.arctan2(obs[1], obs[0]), obs[2]], np.float64)
            a = rng.uniform(-1, 1, 1).astype(np.float32)
            obs, reward, _, truncated, _ = ours.step(a)
            their_obs, their_reward, _, _, _ = theirs.step(2.0 * a)
            worst = max(worst, float(np.abs(obs - their_obs).max()), abs(reward - their_reward))
            steps += 1
            if truncated:
                break
    assert worst < 1e-5, f"Pendulum differs from Pendulum-v1 by {worst} over {steps} steps"
    print(f"Pendulum equals Pendulum-v1 over {steps} steps (largest difference {worst:.1e})")


def rollout(request):
    """The trajectory of `request` ({task, env, seed, actions}; env: keyword arguments of
    the env) as the Python env plays it:
    per step the state, reward and terms (exact: float32 values printed as Python floats),
    and the outcome, until the episode ends or the actions run out."""
    env = ebe_ac.TaskEnv(request["task"], **request["env"])
    state, _ = env.reset(seed=request["seed"])
    steps = [{"state": [float(v) for v in state]}]
    for a in request["actions"]:
        state, reward, terminated, truncated, info = env.step(np.asarray(a, np.float32))
        steps.append({
            "state": [float(v) for v in state],
            "reward": float(np.float32(reward)),
            "terms": [float(np.float32(info[t])) for t in env.term_names],
            "success": info["success"], "failure": info["failure"], "time_out": truncated,
        })
        if terminated or truncated:
            break
    return steps


if __name__ == "__main__":
    if sys.argv[1:] == ["--rollout"]:
        print(json.dumps(rollout(json.load(sys.stdin))))
    else:
        checks()
