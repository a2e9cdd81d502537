"""The EBE-AC project's tasks as Gymnasium environments.

    import gymnasium as gym
    import ebe_ac  # registers the environments
    env = gym.make("ebe_ac/PickAndLift-v0", action_space="cartesian")

`ebe_ac/PickAndLift-v0`, `ebe_ac/PickAndDrag-v0` (the UR3 arm on rapier3d) and
`ebe_ac/Pendulum-v0`; keyword arguments set the env section of a config (see
docs/configs.md: `action_space`, `time_feature`, `reward_offset`, `success_scale`,
`push_terminates`, ...), `config=` names a config file. `ebe_ac.load_policy` reads the
policies of a `learner export` file with numpy alone.
"""
from gymnasium.envs.registration import register

from .envs import Ur3Env, PendulumEnv, TaskEnv
from .policy import load_policy

__all__ = ["TaskEnv", "Ur3Env", "PendulumEnv", "load_policy"]

register(id="ebe_ac/PickAndLift-v0", entry_point="ebe_ac.envs:Ur3Env",
         kwargs={"task": "pick-and-lift"})
register(id="ebe_ac/PickAndDrag-v0", entry_point="ebe_ac.envs:Ur3Env",
         kwargs={"task": "pick-and-drag"})
# 200 steps, as Gymnasium's Pendulum-v1 and configs/pendulum/ (the env section's default,
# 100, is the UR3 tasks' step limit).
register(id="ebe_ac/Pendulum-v0", entry_point="ebe_ac.envs:PendulumEnv",
         kwargs={"max_steps": 200})
