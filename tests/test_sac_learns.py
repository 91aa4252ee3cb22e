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


class OneStepTargets(TargetMatching):
    """The same reward as a one-decision episode (a contextual bandit, like the per-episode action mode)."""

    def step(self, action):
        r = -float(np.sum((np.asarray(action, np.float32) - self.target) ** 2))
        return self.target.copy(), r, True, False, {}


def _bandit_factory(cfg, seed, object_ids):
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    raw = OneStepTargets()
    env = TransformedEnv(GymWrapper(raw, device="cpu"), InitTracker())
    env.set_seed(seed)
    return env, raw


def _prior(tmp_path, n=2000):
    """Transitions of the bandit with their true rewards: half expert (a = t), half uniform random actions."""
    from tensordict import TensorDict

    from agents.prior import save_prior

    rng = np.random.default_rng(7)
    t = rng.uniform(-0.8, 0.8, (n, 6)).astype(np.float32)
    a = np.where(np.arange(n)[:, None] % 2 == 0, t, rng.uniform(-1, 1, (n, 6))).astype(np.float32)
    r = -np.sum((a - t) ** 2, axis=1, keepdims=True).astype(np.float32)
    ones = torch.ones(n, 1, dtype=torch.bool)
    td = TensorDict({"observation": torch.as_tensor(t), "action": torch.as_tensor(a),
                     "next": {"observation": torch.as_tensor(t), "reward": torch.as_tensor(r), "done": ones,
                              "terminated": ones.clone(), "truncated": ~ones}}, batch_size=[n])
    return save_prior(td, {"episodes": n}, tmp_path / "prior")


def _rms(path):
    body, _ = load_actor(path)
    targets = np.random.default_rng(123).uniform(-0.8, 0.8, (500, 6)).astype(np.float32)
    with torch.no_grad():
        loc, _ = body(torch.as_tensor(targets))
    return float(np.sqrt(np.mean((torch.tanh(loc).numpy() - targets) ** 2)))


def test_prior_data_and_a_critic_ensemble_learn_a_bandit_from_few_online_steps(tmp_path):
    """RLPD's recipe: half of every batch from prior transitions, a REDQ ensemble, several updates per step."""
    common = dict(seed=0, total_steps=200, checkpoint_every=100, save_buffer=False, progress=False,
                  learning_starts=0, gradient_steps=4)
    train(SACConfig(**common), tmp_path / "online", env_factory=_bandit_factory)
    train(SACConfig(**common, prior_data=str(_prior(tmp_path)), num_critics=4), tmp_path / "prior_run",
          env_factory=_bandit_factory)
    online, with_prior = _rms(tmp_path / "online" / "final.pt"), _rms(tmp_path / "prior_run" / "final.pt")
    assert with_prior < 0.25, f"with prior data the policy misses by {with_prior:.3f} RMS"
    assert with_prior < 0.6 * online, f"prior data did not help: {with_prior:.3f} vs {online:.3f} RMS online only"


def test_prior_data_of_another_size_is_refused(tmp_path):
    from tensordict import TensorDict

    from agents.prior import save_prior

    n, ones = 10, torch.ones(10, 1, dtype=torch.bool)
    td = TensorDict({"observation": torch.zeros(n, 5), "action": torch.zeros(n, 6),
                     "next": {"observation": torch.zeros(n, 5), "reward": torch.zeros(n, 1), "done": ones,
                              "terminated": ones.clone(), "truncated": ~ones}}, batch_size=[n])
    prior = save_prior(td, {"episodes": n}, tmp_path / "prior")
    cfg = SACConfig(total_steps=50, checkpoint_every=50, progress=False, prior_data=str(prior))
    with pytest.raises(ValueError, match="observations of size 5"):
        train(cfg, tmp_path / "run", env_factory=_factory)


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_correlated_exploration_noise_is_an_ar1_process(tmp_path, rho):
    """With noise_correlation ρ the exploring policy's pre-tanh noise has lag-1 autocorrelation ρ and unit variance."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.sac import SAC

    algo = SAC(SACConfig(noise_correlation=rho, progress=False), env_factory=_factory)
    obs = torch.zeros(1, 6)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # as the trainer collects
        loc, scale = algo.body(obs)
        eps = []
        for t in range(4000):
            td = TensorDict({"observation": obs, "is_init": torch.tensor([[t % 1000 == 0]])}, batch_size=[1])
            a = algo.act(td)["action"].clamp(-1 + 1e-6, 1 - 1e-6)
            eps.append(((torch.atanh(a) - loc) / scale).reshape(-1).numpy())
    e = np.array(eps)  # (steps, 6)
    lag1 = np.mean([np.corrcoef(e[:-1, k], e[1:, k])[0, 1] for k in range(6)])
    assert abs(lag1 - rho) < 0.05, f"lag-1 autocorrelation {lag1:.3f}, expected {rho}"
    assert abs(e.std() - 1.0) < 0.1
    algo.env.close()
