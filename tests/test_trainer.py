"""The shared training loop: compact checkpoints, physics divergences, partial writes, refused settings."""

import csv
import dataclasses

import pytest
import torch

from agents.common import load_checkpoint, truncate_csv
from agents.trainer import CHECKPOINT_NAME, FINAL_NAME
from multifinger.task import TaskConfig

IDS = [0, 10, 20]
OBS_DIM, ACT_DIM = 103, 6  # S of Eq. 7, A of Eq. 8
FLOAT32, BOOL = 4, 1  # bytes


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_checkpoint_holds_only_the_filled_buffer_and_resumes_exactly(tmp_path):
    """200 more transitions add 200 × (S, A, S', r in float32 + done, terminated, truncated as bools) bytes."""
    from agents.sac import SACConfig, train

    cfg = SACConfig(total_steps=200, task=TaskConfig(planner="geometric"), checkpoint_every=100, progress=False)
    per_transition = FLOAT32 * (OBS_DIM + ACT_DIM + OBS_DIM + 1) + 3 * BOOL  # 855 bytes
    # torch.save aligns every tensor's data to 64 bytes: at most 63 bytes of padding per buffer tensor (7 of them)
    # differ between two checkpoints; the rest of a checkpoint (networks, Adam moments, RNGs) has a fixed size
    tolerance = 7 * 64 + 64
    run = tmp_path / "run"
    train(cfg, run, object_ids=IDS)
    size_200 = (run / CHECKPOINT_NAME).stat().st_size
    no_buffer = (run / FINAL_NAME).stat().st_size  # the same state at step 200 without the buffer
    # + the buffer entry's own names, TensorDict metadata and writer cursor (about 2 kB); the whole preallocated
    # capacity (50,000 transitions, 43 MB) would be far outside
    assert abs(size_200 - no_buffer - 200 * per_transition) < tolerance + 4_000
    mid = load_checkpoint(run / CHECKPOINT_NAME)
    stored = mid["buffer"]["transitions"]
    assert {k: v.shape[0] for k, v in stored.items() if isinstance(v, torch.Tensor)} == dict.fromkeys(
        ["observation", "action", "next.observation", "next.reward", "next.done", "next.terminated",
         "next.truncated"], 200)
    assert all(v.dtype in (torch.float32, torch.bool) for v in stored.values() if isinstance(v, torch.Tensor))

    train(dataclasses.replace(cfg, total_steps=400), run, resume=True, object_ids=IDS)
    size_400 = (run / CHECKPOINT_NAME).stat().st_size
    assert abs(size_400 - size_200 - 200 * per_transition) < tolerance, (size_400 - size_200) / 200

    straight = tmp_path / "straight"
    train(dataclasses.replace(cfg, total_steps=400), straight, object_ids=IDS)
    a, b = load_checkpoint(straight / CHECKPOINT_NAME), load_checkpoint(run / CHECKPOINT_NAME)
    for k in a["loss"]:  # actor, critics, target critics, log α
        assert torch.equal(a["loss"][k], b["loss"][k]), k
    for k, v in a["buffer"]["transitions"].items():
        if isinstance(v, torch.Tensor):
            assert torch.equal(v, b["buffer"]["transitions"][k]), k
    assert a["optim"]["actor"]["state"][0]["exp_avg"].equal(b["optim"]["actor"]["state"][0]["exp_avg"])
    assert [r["episode_reward"] for r in _rows(straight / "train.csv")] == \
           [r["episode_reward"] for r in _rows(run / "train.csv")]
    assert [int(r["step"]) for r in _rows(run / "train.csv")] == list(range(50, 401, 50))


class _Diverge:
    """Wraps PickPlaceTask.step and .reset: steps ``step_calls`` raise a PhysicsDivergenceError, and so does the
    first reset after the first of them."""

    def __init__(self, step, reset, step_calls):
        self.step, self.reset, self.step_calls, self.n, self.reset_pending = step, reset, set(step_calls), 0, False

    def on_step(self, task, action):
        from multifinger.scene import PhysicsDivergenceError

        self.n += 1
        if self.n in self.step_calls:
            self.reset_pending = self.n == min(self.step_calls)
            raise PhysicsDivergenceError(f"injected at step call {self.n}")
        return self.step(task, action)

    def on_reset(self, task, *args, **kw):
        from multifinger.scene import PhysicsDivergenceError

        if self.reset_pending:
            self.reset_pending = False
            raise PhysicsDivergenceError("injected at a reset")
        return self.reset(task, *args, **kw)


@pytest.mark.parametrize("num_critics", [2, 3])
def test_a_resumed_run_ends_where_a_straight_run_ends(num_critics, tmp_path):
    """Twin Q and a REDQ ensemble: 50 steps, resumed to 100, equal a straight 100-step run bit for bit."""
    from agents.sac import SACConfig, train

    cfg = SACConfig(total_steps=50, learning_starts=10, batch_size=16, num_critics=num_critics, checkpoint_every=50,
                    task=TaskConfig(planner="geometric"), progress=False)
    train(cfg, tmp_path / "resumed", object_ids=IDS)
    train(dataclasses.replace(cfg, total_steps=100), tmp_path / "resumed", resume=True, object_ids=IDS)
    train(dataclasses.replace(cfg, total_steps=100), tmp_path / "straight", object_ids=IDS)
    a, b = (load_checkpoint(tmp_path / d / FINAL_NAME) for d in ("straight", "resumed"))
    assert a["loss"].keys() == b["loss"].keys()
    for k in a["loss"]:
        assert torch.equal(a["loss"][k], b["loss"][k]), k


@pytest.mark.parametrize("algo", ["sac", "isac"])
def test_a_diverged_episode_is_logged_and_not_learned_from(algo, tmp_path, monkeypatch):
    from multifinger.task import PickPlaceTask

    div = _Diverge(PickPlaceTask.step, PickPlaceTask.reset, [30, 61])
    monkeypatch.setattr(PickPlaceTask, "step", lambda task, action: div.on_step(task, action))
    monkeypatch.setattr(PickPlaceTask, "reset", lambda task, *a, **kw: div.on_reset(task, *a, **kw))
    kw = dict(total_steps=100, learning_starts=25, batch_size=16, checkpoint_every=25,
              task=TaskConfig(max_steps=25, planner="geometric"), progress=False)
    if algo == "sac":
        from agents.sac import SACConfig, train

        cfg = SACConfig(**kw)
    else:
        from agents.masac import MASACConfig, train

        cfg = MASACConfig(algo=algo, **kw)
    with pytest.warns(RuntimeWarning, match="physics divergence"):
        summary = train(cfg, tmp_path, object_ids=IDS)
    assert summary["steps"] == 100
    # step call 30 is env step 30 (the 5th of episode 1): the step counter stays at 29, so call 61 is env step 60
    events = [(e["event"], int(e["step"])) for e in _rows(tmp_path / "events.csv")]
    assert events == [("physics_error", 30), ("reset_physics_error", 30), ("physics_error", 60)]
    assert all("injected" in e["error"] for e in _rows(tmp_path / "events.csv"))
    rows = _rows(tmp_path / "train.csv")
    assert [int(r["episode_length"]) for r in rows] == [25, 25, 25]  # the two cut episodes have no row
    assert [int(r["step"]) for r in rows] == [25, 54, 84]
    final = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert final["step"] == 84 and summary["episodes"] == 3
    lengths = {v.shape[0] for v in final["buffer"]["transitions"].values() if isinstance(v, torch.Tensor)}
    assert lengths == {84}  # every counted step stored once, the diverged steps not at all


def test_truncate_csv_drops_later_rows_and_a_half_written_line(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("step,episode,x\r\n50,0,1.5\r\n100,1,2\r\n150,2,3\r\n20")  # a kill cut the last row at "20"
    truncate_csv(p, 100)
    assert p.read_bytes().decode() == "step,episode,x\r\n50,0,1.5\r\n100,1,2\r\n"
    p.write_text("step,episode,x\r\n50,0\r\n")  # a complete line with fields missing is not a row either
    truncate_csv(p, 100)
    assert p.read_bytes().decode() == "step,episode,x\r\n"
    p.write_text("step,epi")  # not even the header
    truncate_csv(p, 100)
    assert p.read_bytes().decode() == ""


def test_fresh_run_removes_partial_writes_and_rows_of_a_run_killed_before_its_first_checkpoint(tmp_path):
    from agents.sac import SACConfig, train

    (tmp_path / ".checkpoint.pt.abc123.tmp").write_bytes(b"half a checkpoint")
    (tmp_path / "train.csv").write_text("step,episode\r\n50,0\r\n")
    (tmp_path / "notes.txt").write_text("mine")
    cfg = SACConfig(total_steps=50, task=TaskConfig(planner="geometric"), checkpoint_every=50, progress=False)
    train(cfg, tmp_path, object_ids=IDS)
    assert not list(tmp_path.glob(".*.tmp"))
    assert [int(r["step"]) for r in _rows(tmp_path / "train.csv")] == [50]
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_resume_refuses_a_checkpoint_of_another_format(tmp_path):
    from agents.common import CheckpointError, save_checkpoint
    from agents.sac import SACConfig, train

    save_checkpoint(tmp_path / CHECKPOINT_NAME, {"kind": "sac", "meta": {}, "config": {}})
    with pytest.raises(CheckpointError, match="format 1"):
        train(SACConfig(task=TaskConfig(planner="geometric"), progress=False), tmp_path, resume=True, object_ids=IDS)


def _final_state(run):
    data = load_checkpoint(run / FINAL_NAME)
    return data.get("loss") or data["losses"]


def _assert_same_state(a, b):
    if isinstance(a, dict) and not isinstance(a, torch.Tensor):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same_state(a[k], b[k])
    else:
        assert torch.equal(a, b)


@pytest.mark.parametrize("algo", ["sac", "isac"])
def test_one_env_worker_runs_the_in_process_episodes(algo, tmp_path):
    """env_workers=1 runs the env in a worker process: with random actions throughout (no update, so acting one
    round behind the updates changes nothing), the same episodes and transitions, bit for bit."""
    from agents.masac import MASACConfig
    from agents.masac import train as train_masac
    from agents.sac import SACConfig
    from agents.sac import train as train_sac

    kw = dict(total_steps=60, learning_starts=60, checkpoint_every=20, task=TaskConfig(max_steps=20, planner="geometric"),
              progress=False)
    cfg, run = (SACConfig(**kw), train_sac) if algo == "sac" else (MASACConfig(algo="isac", **kw), train_masac)
    run(cfg, tmp_path / "local", object_ids=IDS)
    summary = run(dataclasses.replace(cfg, env_workers=1), tmp_path / "worker", object_ids=IDS)
    assert summary["env_workers"] == 1 and summary["steps"] == 60
    a, b = (load_checkpoint(tmp_path / d / CHECKPOINT_NAME)["buffer"]["transitions"] for d in ("local", "worker"))
    _assert_same_state(a, b)
    cols = ("step", "object_id", "episode_reward", "max_lift_m")
    assert [[r[c] for c in cols] for r in _rows(tmp_path / "local" / "train.csv")] == \
           [[r[c] for c in cols] for r in _rows(tmp_path / "worker" / "train.csv")]


def test_two_env_workers_resume_exactly_and_recycling_them_changes_nothing(tmp_path, monkeypatch):
    """Two envs in rounds: a run resumed from a checkpoint between rounds (updates still pending there), and one whose
    workers are replaced after every round, end with the straight run's parameters; the two envs draw different
    episodes."""
    from agents import envpool
    from agents.sac import SACConfig, train

    cfg = SACConfig(total_steps=80, learning_starts=20, batch_size=16, checkpoint_every=40, env_workers=2,
                    task=TaskConfig(max_steps=20, planner="geometric"), progress=False)
    train(cfg, tmp_path / "straight", object_ids=IDS)
    train(dataclasses.replace(cfg, total_steps=40), tmp_path / "resumed", object_ids=IDS)
    assert load_checkpoint(tmp_path / "resumed" / CHECKPOINT_NAME)["due"] == [39, 40]  # to run during the next reset
    train(cfg, tmp_path / "resumed", resume=True, object_ids=IDS)
    monkeypatch.setattr(envpool, "RECYCLE_EPISODES", 1)
    train(cfg, tmp_path / "recycled", object_ids=IDS)
    straight = _final_state(tmp_path / "straight")
    for other in ("resumed", "recycled"):
        _assert_same_state(straight, _final_state(tmp_path / other))
    rows = [_rows(tmp_path / d / "train.csv") for d in ("straight", "resumed", "recycled")]
    cols = ("step", "episode", "object_id", "episode_reward", "actor_loss")  # all but wall_s
    assert [[r[c] for c in cols] for r in rows[0]] == [[r[c] for c in cols] for r in rows[1]] == \
           [[r[c] for c in cols] for r in rows[2]]
    # two 20-step episodes per round, their steps interleaved: the first env's ends at 39, the second's at 40
    assert [int(r["step"]) for r in rows[0]] == [39, 40, 79, 80]
    seeds = {(r["object_id"], r["episode_reward"]) for r in rows[0]}
    assert len(seeds) == 4  # four different episodes, none repeated by the second env


def test_env_worker_messages_carry_tensordicts_by_value_as_arrays():
    """A step's message (a nested TensorDict of every dtype the env uses, plus plain values) arrives equal, with its
    dtypes and batch size, written as arrays: smaller than torch's own pickling of the same message."""
    import io
    import pickle

    from tensordict import TensorDict

    from agents.envpool import _ByValue

    td = TensorDict({"observation": torch.randn(2, 37, dtype=torch.float64), "action": torch.randn(2, 5),
                     "is_init": torch.tensor([[True], [False]]), "count": torch.arange(2),
                     "half": torch.randn(2, 3).to(torch.bfloat16),
                     "next": TensorDict({"reward": torch.randn(2, 1), "done": torch.zeros(2, 1, dtype=torch.bool)},
                                        batch_size=[2])}, batch_size=[2])
    msg = ("ok", (td, {"reason": None, "max_lift_m": 0.1}))
    buf = io.BytesIO()
    _ByValue(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(msg)
    status, (back, info) = pickle.loads(buf.getvalue())
    assert status == "ok" and info == msg[1][1] and back.batch_size == td.batch_size
    for key in td.keys(include_nested=True, leaves_only=True):
        assert back[key].dtype == td[key].dtype and torch.equal(back[key], td[key]), key
    back["action"] += 1  # the arrays are the message's own, writable memory
    assert len(buf.getvalue()) < len(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))


def test_env_workers_settings_are_checked():
    from agents.sac import SACConfig

    with pytest.raises(ValueError, match="env_workers must be >= 0"):
        SACConfig(env_workers=-1)
    with pytest.raises(ValueError, match="noise_correlation=0.5 follows one episode"):
        SACConfig(env_workers=2, noise_correlation=0.5)


def test_a_dead_env_worker_is_reported_in_one_line():
    import functools
    import os
    import signal

    from agents import envpool
    from agents.sac import SAC, SACConfig, make_env

    cfg = SACConfig(task=TaskConfig(max_steps=20, planner="geometric"), progress=False)
    envs = envpool.WorkerEnvs(functools.partial(make_env, cfg, object_ids=IDS), 0, 1, SAC.rng_of)
    try:
        (td, errors), = envs.reset_all()
        assert errors == [] and td["observation"].shape[-1] == OBS_DIM
        os.kill(envs._procs[0].pid, signal.SIGKILL)
        envs._procs[0].join()
        with pytest.raises(RuntimeError, match=r"env worker 0 \(pid \d+\) died \(exit code -9\)"):
            envs.reset_all()
    finally:
        envs.close()
