"""The SAC learner against a task whose optimum is known in closed form (independent of the robot env).

Each step shows a random target t ∈ [-0.8, 0.8]^6 and pays −|a − t|²; the optimal deterministic policy
is a = t (return 0).  Uniform random actions miss by ≈ 0.64 per coordinate in RMS; a learner that works
gets well below that within a couple of thousand steps.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.sac import SACConfig, load_actor, train


class TargetMatching(gym.Env):
    """Observation: a random target; reward: minus the squared distance of the action to it; 50 steps."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.t = 0

    def _obs(self) -> np.ndarray:
        self.target = self.np_random.uniform(-0.8, 0.8, 6).astype(np.float32)
        return self.target.copy()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        r = -float(np.sum((np.asarray(action, np.float32) - self.target) ** 2))
        self.t += 1
        return self._obs(), r, False, self.t >= 50, {}


def _factory(cfg, seed, object_ids):
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    raw = TargetMatching()
    env = TransformedEnv(GymWrapper(raw, device="cpu"), InitTracker())
    env.set_seed(seed)
    return env, raw


@pytest.mark.parametrize("seed", [0])
def test_sac_learns_the_known_optimum(tmp_path, seed):
    cfg = SACConfig(seed=seed, total_steps=2500, checkpoint_every=500, save_buffer=False, progress=False)
    train(cfg, tmp_path / "run", env_factory=_factory)
    body, _ = load_actor(tmp_path / "run" / "final.pt")
    rng = np.random.default_rng(123)
    targets = rng.uniform(-0.8, 0.8, (500, 6)).astype(np.float32)
    with torch.no_grad():
        loc, _ = body(torch.as_tensor(targets))
    rms = float(np.sqrt(np.mean((torch.tanh(loc).numpy() - targets) ** 2)))
    random_rms = float(np.sqrt(np.mean((rng.uniform(-1, 1, targets.shape) - targets) ** 2)))
    assert random_rms > 0.6
    assert rms < 0.2, f"deterministic policy misses the target by {rms:.3f} RMS (random: {random_rms:.3f})"
