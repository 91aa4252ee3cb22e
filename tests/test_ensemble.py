"""``loss: fused``: the batched critic ensemble computes TorchRL's SAC and REDQ losses, trains, resumes exactly."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from tensordict import TensorDict

from agents.common import QNet, actor_body, load_checkpoint, sac_loss, tanh_normal_actor
from agents.ensemble import CriticEnsemble, FusedSACLoss, squashed_gaussian
from agents.sac import SACConfig, critics_of, train
from agents.trainer import FINAL_NAME

OBS, ACT, B = 12, 4, 32
HIDDEN = (16, 16)


def _pair(n: int):
    """TorchRL's loss (SACLoss for n = 2, REDQLoss otherwise) and the fused one on the same actor, with the fused
    critics and targets set to TorchRL's (the targets first moved off the online critics)."""
    from torchrl.data import Bounded
    from torchrl.modules import ValueOperator

    torch.manual_seed(0)
    cfg = SACConfig(num_critics=n, hidden=HIDDEN, progress=False)
    spec = Bounded(-torch.ones(ACT), torch.ones(ACT), (ACT,))
    body = actor_body(OBS, ACT, HIDDEN)
    ref, updater, _ = sac_loss(cfg, tanh_normal_actor(body, "observation", "action", spec),
                               ValueOperator(QNet(OBS, ACT, HIDDEN), in_keys=["observation", "action"]), spec,
                               num_critics=n)
    fused = FusedSACLoss(body, CriticEnsemble(n, OBS, ACT, HIDDEN), cfg.gamma, cfg.alpha_init, -float(ACT))
    with torch.no_grad():
        for key, t in ref.target_qvalue_network_params.items(True, True):
            t.add_(0.05 * torch.randn_like(t))
        online = {".".join(k[1:]): v for k, v in ref.qvalue_network_params.items(True, True)}
        target = {".".join(k[1:]): v for k, v in ref.target_qvalue_network_params.items(True, True)}
        for k, p in fused.critics.named_parameters():
            p.copy_(online[k])
        for k, t in fused.target_params().items():
            t.copy_(target[k])
        ref.log_alpha.fill_(-1.7)
        fused.log_alpha.fill_(-1.7)
    return ref, updater, fused


def _batch():
    g = torch.Generator().manual_seed(3)
    return TensorDict({"observation": torch.randn(B, OBS, generator=g),
                       "action": torch.rand(B, ACT, generator=g) * 2 - 1,
                       ("next", "observation"): torch.randn(B, OBS, generator=g),
                       ("next", "reward"): torch.randn(B, 1, generator=g),
                       ("next", "done"): torch.rand(B, 1, generator=g) < 0.3,
                       ("next", "terminated"): torch.rand(B, 1, generator=g) < 0.2,
                       ("next", "truncated"): torch.zeros(B, 1, dtype=torch.bool)}, [B])


@pytest.mark.parametrize("n", [2, 5])
def test_fused_losses_and_gradients_equal_torchrls(n):
    """The same parameters, batch and random stream: every loss, the statistics and every gradient agree with
    TorchRL's SACLoss (n = 2) or REDQLoss (n = 5) to float32 rounding."""
    ref, _, fused = _pair(n)
    batch = _batch()
    outs, grads = [], []
    for loss, critic_params in ((ref, lambda: [ref.qvalue_network_params[("module",) + tuple(k.split("."))]
                                               for k, _ in fused.critics.named_parameters()]),
                                (fused, lambda: list(fused.critics.parameters()))):
        torch.manual_seed(11)
        out = loss(batch.clone())
        outs.append({k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")})
        params = [*fused.actor.parameters(), *critic_params(), loss.log_alpha]
        grads.append(torch.autograd.grad(out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"], params,
                                         allow_unused=True))
    for k, v in outs[0].items():
        assert outs[1][k] == pytest.approx(v, rel=1e-5, abs=1e-6), k
    assert outs[0]["loss_qvalue"] > 0 and outs[0]["alpha"] == pytest.approx(np.exp(-1.7), rel=1e-6)
    for a, b in zip(*grads):
        assert a is not None and b is not None
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-6)


def test_soft_update_equals_torchrls():
    ref, updater, fused = _pair(2)
    with torch.no_grad():  # move the online critics, so that the update has something to do
        for p in fused.critics.parameters():
            p.add_(1.0)
        for p in ref.qvalue_network_params.values(True, True):
            p.add_(1.0)
    updater.step()
    fused.soft_update(SACConfig().tau)
    for k, t in fused.target_params().items():
        torch.testing.assert_close(t, ref.target_qvalue_network_params[("module",) + tuple(k.split("."))],
                                   rtol=0, atol=1e-7)


def test_squashed_gaussian_matches_the_change_of_variables():
    """log π(a) = log N(u) − Σ log(1 − tanh²u), checked against torch.distributions for moderate u."""
    loc, scale, eps = torch.tensor([[0.3, -0.5]]), torch.tensor([[0.4, 1.2]]), torch.tensor([[0.7, -0.2]])
    a, lp = squashed_gaussian(loc, scale, eps)
    u = loc + scale * eps
    expected = torch.distributions.Normal(loc, scale).log_prob(u).sum(-1) - torch.log(1 - torch.tanh(u) ** 2).sum(-1)
    torch.testing.assert_close(a, torch.tanh(u))
    torch.testing.assert_close(lp, expected, rtol=1e-5, atol=1e-6)


def test_ensemble_members_are_independent_qnets():
    """Member i of the ensemble, read back as a QNet by critics_of, gives the ensemble's i-th output."""
    torch.manual_seed(0)
    obs_dim = 103  # S of Eq. 7, whose κ/τ slots kt_scale scales
    ens = CriticEnsemble(3, obs_dim, ACT, HIDDEN, kt_scale=0.5)
    data = {"loss": {f"critics.{k}": v for k, v in ens.state_dict().items()},
            "meta": {"obs_dim": obs_dim, "act_dim": ACT, "hidden": list(HIDDEN), "layer_norm": True, "kt_scale": 0.5}}
    obs, act = torch.randn(7, obs_dim), torch.rand(7, ACT)
    with torch.no_grad():
        together = ens(obs, act)
        nets = critics_of(data, "in-memory")
        assert len(nets) == 3
        for i, q in enumerate(nets):
            torch.testing.assert_close(q(obs, act).squeeze(-1), together[i])
    assert not torch.allclose(together[0], together[1])  # each member its own initialisation


class _Bandit(gym.Env):
    """One step: a random target in [-0.8, 0.8]^3 shown, −|a − t|² paid."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.target = self.np_random.uniform(-0.8, 0.8, 3).astype(np.float32)
        return self.target.copy(), {}

    def step(self, action):
        r = -float(np.sum((np.asarray(action, np.float32) - self.target) ** 2))
        return self.target.copy(), r, True, False, {}


def _factory(cfg, seed, object_ids):
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    raw = _Bandit()
    env = TransformedEnv(GymWrapper(raw, device="cpu"), InitTracker())
    env.set_seed(seed)
    return env, raw


def test_a_fused_run_resumes_exactly_and_learns(tmp_path):
    """60 steps resumed to 400 end where a straight 400-step run ends, bit for bit; the bandit is learned."""
    from multifinger.task import TaskConfig

    cfg = SACConfig(loss="fused", num_critics=4, total_steps=60, learning_starts=20, batch_size=32,
                    checkpoint_every=60, gradient_steps=2, task=TaskConfig(max_steps=1), progress=False)
    train(cfg, tmp_path / "resumed", env_factory=_factory)
    train(dataclasses.replace(cfg, total_steps=400), tmp_path / "resumed", resume=True, env_factory=_factory)
    train(dataclasses.replace(cfg, total_steps=400), tmp_path / "straight", env_factory=_factory)
    a, b = (load_checkpoint(tmp_path / d / FINAL_NAME) for d in ("straight", "resumed"))
    assert a["loss"].keys() == b["loss"].keys() and any(k.startswith("target_") for k in a["loss"])
    for k in a["loss"]:
        assert torch.equal(a["loss"][k], b["loss"][k]), k
    from agents.sac import load_actor

    body, _ = load_actor(tmp_path / "straight" / FINAL_NAME)
    targets = torch.as_tensor(np.random.default_rng(5).uniform(-0.8, 0.8, (200, 3)), dtype=torch.float32)
    with torch.no_grad():
        rms = float(torch.sqrt(torch.mean((torch.tanh(body(targets)[0]) - targets) ** 2)))
    assert rms < 0.3, f"the fused learner misses the bandit's targets by {rms:.3f} RMS (random: ~0.64)"


def test_loss_setting_is_checked():
    with pytest.raises(ValueError, match="loss must be"):
        SACConfig(loss="jax")
    with pytest.raises(ValueError, match="compile=true"):
        SACConfig(loss="fused", compile=True)
    from agents.masac import MASACConfig

    assert "loss" not in {f.name for f in dataclasses.fields(MASACConfig)}  # the multi-agent SACs refuse the key
