"""Gymnasium environments over the Rust tasks (`ebe_ac._native.Env`): the same physics,
rules and rewards as the actors of the distributed system, step for step."""
import json

import gymnasium as gym
import numpy as np

from . import _native


def _toml(value):
    """A Python value as a TOML literal (bool, number, string, list of those)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise TypeError(f"env setting {value!r}: expected a bool, number, string or list")


class TaskEnv(gym.Env):
    """One of the project's tasks. Observations are the state s (float32); the heuristic
    z that EBE-AC's pi_z sees is `info["z"]`. Actions are in [-1, 1]. `reward` is what
    training is paid under the env settings (offset and success scale included); the
    paper's reward, every reward term, success, the failure's kind and the time-out are in
    `info`. An episode ends with success or failure (`terminated`) or at the step limit
    (`truncated`). `reset(seed=s)` starts the episode the Rust env starts from seed s;
    `reset()` draws the next seed from the env's generator. `task_rules=True` plays the
    task's own episode rules and the paper's reward whatever the settings changed, as
    `learner eval` and every evaluation do."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task, render_mode=None, config=None, task_rules=False, **env):
        sets = [f"env.{key}={_toml(value)}" for key, value in env.items()]
        self._env = _native.Env(task, config, sets, task_rules)
        state, z, action, self.max_steps, self.term_names = self._env.spec()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (state,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (action,), np.float32)
        self.z_size = z
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected one of {self.metadata['render_modes']}")
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        state, z = self._env.reset(episode_seed)
        return np.asarray(state, np.float32), {"z": np.asarray(z, np.float32), "seed": episode_seed}

    def step(self, action):
        action = np.asarray(action, np.float32).reshape(-1)
        state, z, reward, terms, success, failure, time_out = self._env.step(action.tolist())
        info = {name: value for name, value in zip(self.term_names, terms)}
        info.update(z=np.asarray(z, np.float32), success=success, failure=failure,
                    time_out=time_out, paper_reward=float(sum(terms)))
        terminated = success or bool(failure)
        return np.asarray(state, np.float32), float(reward), terminated, time_out, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        height, width, rgb = self._env.render()
        return np.frombuffer(bytes(rgb), np.uint8).reshape(height, width, 3)


class Ur3Env(TaskEnv):
    """Pick-and-Lift or Pick-and-Drag on the UR3 arm, with the scripted expert."""

    def expert_action(self):
        """The scripted expert's action for the current observation (the expert that
        proves the task solvable and starts the curriculum's expert episodes)."""
        return np.asarray(self._env.expert_action(), np.float32)


class PendulumEnv(TaskEnv):
    """The classic torque-limited pendulum swing-up (no renderer)."""

    metadata = {"render_modes": [], "render_fps": 20}

    def __init__(self, render_mode=None, config=None, task_rules=False, **env):
        super().__init__("pendulum", render_mode=render_mode, config=config,
                         task_rules=task_rules, **env)
