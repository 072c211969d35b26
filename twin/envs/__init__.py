"""Reinforcement-learning environments over THE control loop (docs/envs.md).

Importing this package registers ``catheter_twin/Catheter-v0`` with Gymnasium
(:class:`~twin.envs.catheter.CatheterEnv`, time limit :data:`~twin.envs.catheter.MAX_EPISODE_STEPS`)::

    import gymnasium as gym
    import twin.envs  # noqa: F401 (registers the env)

    env = gym.make("catheter_twin/Catheter-v0", sensor="truth")

``gym.make("twin.envs:catheter_twin/Catheter-v0")`` imports the package itself (Gymnasium's
``module:id`` form; Gymnasium 1.x has no entry-point plugins that could register it on import).
"""

from gymnasium.envs.registration import register, registry

from twin.envs.catheter import MAX_EPISODE_STEPS, OBSERVATION_NAMES, CatheterEnv, reward

__all__ = ["CatheterEnv", "ENV_ID", "MAX_EPISODE_STEPS", "OBSERVATION_NAMES", "reward"]

ENV_ID = "catheter_twin/Catheter-v0"
"""The registered id."""

if ENV_ID not in registry:  # a re-import (importlib.reload) must not warn about a re-registration
    register(
        id=ENV_ID,
        entry_point="twin.envs.catheter:CatheterEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
