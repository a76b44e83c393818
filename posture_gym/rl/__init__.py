"""Reinforcement-learning baselines: stable-baselines3 agents on the native vector envs (``rl`` extra)."""

from posture_gym.rl.training import (
    ALGORITHMS,
    TRAINING_PUSH,
    algorithm_of,
    check_agent,
    learning_curve,
    load_agent,
    make_training_env,
    train,
)
from posture_gym.rl.vec_envs import NativeVecEnv, ScenarioVecEnv

__all__ = [
    "ALGORITHMS",
    "TRAINING_PUSH",
    "NativeVecEnv",
    "ScenarioVecEnv",
    "algorithm_of",
    "check_agent",
    "learning_curve",
    "load_agent",
    "make_training_env",
    "train",
]
