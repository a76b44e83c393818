"""Reinforcement-learning baselines: stable-baselines3 agents on the native vector envs (``rl`` extra)."""

from posture_gym.rl.training import (
    ALGORITHMS,
    TRAINING_PUSH,
    TrainingInterrupted,
    algorithm_of,
    check_agent,
    learn_to,
    learning_curve,
    load_agent,
    make_training_env,
    new_agent,
    planned_steps,
    ppo_rollout,
    resume_agent,
    steps_per_update,
    train,
    training_robots,
)
from posture_gym.rl.vec_envs import NativeVecEnv, ScenarioVecEnv

__all__ = [
    "ALGORITHMS",
    "TRAINING_PUSH",
    "NativeVecEnv",
    "ScenarioVecEnv",
    "TrainingInterrupted",
    "algorithm_of",
    "check_agent",
    "learn_to",
    "learning_curve",
    "load_agent",
    "make_training_env",
    "new_agent",
    "planned_steps",
    "ppo_rollout",
    "resume_agent",
    "steps_per_update",
    "train",
    "training_robots",
]
