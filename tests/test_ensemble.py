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


def test_a_run_given_a_relative_folder_names_its_final_checkpoint_absolutely(tmp_path, monkeypatch):
    """The report pairs an evaluation with its training run by the checkpoint's path; an evaluation records it
    resolved, so the run's summary must too, whatever folder the run was given."""
    from multifinger.task import TaskConfig

    monkeypatch.chdir(tmp_path)
    cfg = SACConfig(loss="fused", total_steps=20, learning_starts=10, batch_size=8, checkpoint_every=20,
                    task=TaskConfig(max_steps=1), progress=False)
    summary = train(cfg, "run", env_factory=_factory)
    assert summary["final_checkpoint"] == str((tmp_path / "run" / FINAL_NAME).resolve())


def test_loss_setting_is_checked():
    with pytest.raises(ValueError, match="loss must be"):
        SACConfig(loss="jax")
    with pytest.raises(ValueError, match="compile=true"):
        SACConfig(loss="fused", compile=True)
    from agents.masac import MASACConfig

    with pytest.raises(ValueError, match="loss must be"):
        MASACConfig(loss="vmap")
    assert MASACConfig(loss="fused").loss == "fused"


# ------------------------------------------------------------------ the multi-agent SACs' per-group losses
def _team(algo: str, share: bool):
    """MASAC/ISAC's TorchRL losses and fused ones on the same actors, with the fused critics and targets set to
    TorchRL's (the targets first moved off the online critics); built from the env's specs, without a scene."""
    from torchrl.data import Bounded, Composite, Unbounded

    from agents.masac import GROUPS, MASACConfig, make_actor_critic, make_losses, observation_slots
    from multifinger.task import ObservationLayout

    layout = ObservationLayout(10, "paper", False)
    slots = observation_slots(layout)
    n = {g: len(a) for g, a in GROUPS.items()}
    act = {"wrist": 2, "finger": 1}

    class Specs:  # what make_actor_critic and make_losses read of the wrapped PettingZoo env
        full_observation_spec = Composite(
            {"state": Unbounded((layout.dim,)),
             **{g: Composite({"observation": Unbounded((n[g], len(slots[a[0]])))}, shape=(n[g],))
                for g, a in GROUPS.items()}})
        full_action_spec = Composite(
            {g: Composite({"action": Bounded(-1.0, 1.0, (n[g], act[g]))}, shape=(n[g],)) for g in GROUPS})

    torch.manual_seed(0)
    cfg = MASACConfig(algo=algo, share_fingers=share, hidden=HIDDEN, kt_scale=0.5, progress=False)
    fused_cfg = dataclasses.replace(cfg, loss="fused")
    actors, bodies, qvalues = make_actor_critic(cfg, Specs, layout)
    ref = make_losses(cfg, actors, bodies, qvalues, Specs)
    fused = make_losses(fused_cfg, actors, bodies, make_actor_critic(fused_cfg, Specs, layout)[2], Specs)
    with torch.no_grad():
        for g in GROUPS:
            r, f = ref[0][g], fused[0][g]
            for k, t in r.target_qvalue_network_params.items(True, True):
                if k[-3] == "params":  # the weights, not the unit factors (buffers)
                    t.add_(0.05 * torch.randn_like(t))
            for mine, theirs in ((dict(f.critics.named_parameters()), r.qvalue_network_params),
                                 (f.target_params(), r.target_qvalue_network_params)):
                by_layer = {k[-2:]: v for k, v in theirs.items(True, True) if k[-3] == "params"}
                for name, p in mine.items():
                    layer, kind = name.split(".")[-2:]  # ensemble.net.<layer>.<weight|bias>
                    p.copy_(by_layer[(layer, kind)].reshape(p.shape))  # [2, (k,) ...] → [2k, ...], twin-major
            r.log_alpha.fill_(-1.3)
            f.log_alpha.fill_(-1.3)
    return cfg, fused_cfg, actors, bodies, ref, fused, n, act, layout.dim, slots


def _team_batch(n, act, state_dim, slots):
    from agents.masac import GROUPS

    g_ = torch.Generator().manual_seed(5)
    td = {"state": torch.randn(B, state_dim, generator=g_), ("next", "state"): torch.randn(B, state_dim, generator=g_)}
    for g, agents in GROUPS.items():
        d = len(slots[agents[0]])
        td.update({(g, "observation"): torch.randn(B, n[g], d, generator=g_),
                   (g, "action"): torch.rand(B, n[g], act[g], generator=g_) * 2 - 1,
                   ("next", g, "observation"): torch.randn(B, n[g], d, generator=g_),
                   ("next", g, "reward"): torch.randn(B, n[g], 1, generator=g_),
                   ("next", g, "terminated"): torch.rand(B, n[g], 1, generator=g_) < 0.2})
        td[("next", g, "done")] = td[("next", g, "terminated")].clone()
        td[("next", g, "truncated")] = torch.zeros(B, n[g], 1, dtype=torch.bool)
    out = TensorDict({}, [B])
    for k, v in td.items():
        out[k] = v
    for g in GROUPS:  # the groups' entries carry the agent dimension, as in the wrapped env's data
        out[g].batch_size = [B, n[g]]
        out["next", g].batch_size = [B, n[g]]
    return out


@pytest.mark.parametrize("algo,share", [("masac", True), ("masac", False), ("isac", True), ("isac", False)])
def test_fused_group_losses_and_gradients_equal_torchrls(algo, share):
    """MASAC's central and ISAC's local critics, shared or one per agent: the same parameters, batch and random
    stream give every group's losses, statistics and gradients of TorchRL's per-group SACLoss to float32 rounding."""
    from agents.masac import GROUPS, group_losses

    cfg, fused_cfg, actors, bodies, ref, fused, n, act, state_dim, slots = _team(algo, share)
    batch = _team_batch(n, act, state_dim, slots)
    results = []
    for c, (losses, _, _) in ((cfg, ref), (fused_cfg, fused)):
        torch.manual_seed(11)
        out = group_losses(c, losses, actors, batch.clone())
        total = sum(o["loss_actor"] + o["loss_qvalue"] + o["loss_alpha"] for o in out.values())
        stats = {(g, k): float(o[k].detach()) for g, o in out.items() for k in LOSS_KEYS}
        results.append((stats, total))
    params = [p for b in bodies.values() for p in b.parameters()]
    grads = [torch.autograd.grad(total, params) for _, total in results]
    for key, v in results[0][0].items():
        assert results[1][0][key] == pytest.approx(v, rel=1e-5, abs=1e-6), key
    for a, b in zip(*grads):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-6)
    for g in GROUPS:  # the critics' gradients, through each one's own parameters
        r, f = ref[0][g], fused[0][g]
        torch.manual_seed(11)
        q_ref = sum(o["loss_qvalue"] for o in group_losses(cfg, ref[0], actors, batch.clone()).values())
        torch.manual_seed(11)
        q_fused = sum(o["loss_qvalue"] for o in group_losses(fused_cfg, fused[0], actors, batch.clone()).values())
        theirs = {k[-2:]: v for k, v in r.qvalue_network_params.items(True, True) if k[-3] == "params"}
        names = list(dict(f.critics.named_parameters()))
        g_ref = torch.autograd.grad(q_ref, [theirs[tuple(k.split(".")[-2:])] for k in names])
        g_fused = torch.autograd.grad(q_fused, list(f.critics.parameters()))
        for a, b in zip(g_ref, g_fused):
            torch.testing.assert_close(b, a.reshape(b.shape), rtol=1e-4, atol=1e-6)
    assert results[0][0][("finger", "loss_qvalue")] > 0


LOSS_KEYS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
