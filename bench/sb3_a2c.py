"""Stable-Baselines3's own A2C on LunarLander-v3 with RL Zoo's settings (the
ones configs/a2c/lunarlander.toml started from): a reference run to set
beside lockstep's, not a dependency. Measured with stable-baselines3 2.9.2,
torch 2.16.0, gymnasium 1.4.0 (box2d 2.3.10), all from PyPI, in a venv of
its own (python3 -m venv V && V/bin/pip install stable-baselines3==2.9.2
torch==2.16.0 "gymnasium[box2d]==1.4.0"); one torch thread.

Usage: V/bin/python bench/sb3_a2c.py SEED [STEPS]
Prints the greedy (deterministic) mean return over 100 episodes, as
`lockstep eval --deterministic --episodes 100` does.
"""
import sys

import torch
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

torch.set_num_threads(1)
seed = int(sys.argv[1])
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 200_000
# RL Zoo's hyperparams/a2c.yml for LunarLander: 8 envs x 5 steps, gamma
# 0.995, lr 8.3e-4 decayed linearly to 0, entropy 1e-5; SB3's defaults
# for the rest (RMSprop alpha 0.99 eps 1e-5, value weight 0.5, gradient
# norm 0.5, 64-64 tanh nets, n-step returns).
model = A2C("MlpPolicy", make_vec_env("LunarLander-v3", n_envs=8, seed=seed), n_steps=5,
            gamma=0.995, learning_rate=lambda remaining: remaining * 8.3e-4, ent_coef=1e-5,
            seed=seed, verbose=0)
model.learn(steps)
# A seeded evaluation env: without one, every run evaluates other episodes.
evaluation = make_vec_env("LunarLander-v3", n_envs=1, seed=seed + 10_000)
mean, std = evaluate_policy(model, evaluation, n_eval_episodes=100, deterministic=True, warn=False)
print(f"seed {seed}, {steps} steps: greedy {mean:.1f} +- {std:.1f} over 100 episodes")
