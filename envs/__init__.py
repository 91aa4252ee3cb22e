"""Gymnasium and PettingZoo facades over the multifinger scene.

Importing this package registers ``multifinger/SoftGrasp-v0`` with Gymnasium.  The multi-agent env
follows PettingZoo's versioned-module convention: ``envs.soft_grasp_v0.parallel_env(**kwargs)``.
"""

import gymnasium as gym

ENV_ID = "multifinger/SoftGrasp-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="envs.soft_grasp:SoftGraspEnv")
