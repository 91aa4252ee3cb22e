"""An episode is a function of (config, object, seed, policy) only — not of what ran before it.

The records compared here hold the episode's outcome at full float precision (``max_lift_m`` and the
object's final position), so equal records mean bit-equal physics, not just equal rounded numbers.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from agents.evaluation import EvalSpec, episode_seed, evaluate, run_episode
from agents.registry import make_policy
from multifinger.task import PHYSICS_ERROR, PickPlaceTask

ROOT = Path(__file__).resolve().parents[1]
# the order matters for the check: object 30 after objects 0, 10 and 20 in one process gave another
# outcome than object 30 alone when the scene restored a saved state instead of rebuilding the world
PROBE, BEFORE = 30, (0, 10, 20)


def _record(task, policy, object_id: int, repeat: int = 0) -> dict:
    rec = run_episode(task, policy, object_id, repeat, episode_seed(0, repeat, object_id))
    rec.pop("duration_s")
    return rec


def _fresh_process_records(policy: str, object_ids, extra: dict | None = None) -> list[dict]:
    """Each episode as the first episode of a new Python process."""
    code = ("import json, sys; from agents.evaluation import run_episode, episode_seed; "
            "from agents.registry import make_policy; from multifinger.task import PickPlaceTask; "
            "a = json.loads(sys.argv[1]); t = PickPlaceTask(); p = make_policy(a['policy'], **a['kw']); "
            "r = run_episode(t, p, a['oid'], a['rep'], episode_seed(0, a['rep'], a['oid'])); r.pop('duration_s'); "
            "print(json.dumps(r))")
    out = []
    for oid, rep in object_ids:
        arg = json.dumps({"policy": policy, "kw": extra or {}, "oid": oid, "rep": rep})
        res = subprocess.run([sys.executable, "-c", code, arg], cwd=ROOT, capture_output=True, text=True, check=True)
        out.append(json.loads(res.stdout.strip().splitlines()[-1]))
    return out


def test_episode_does_not_depend_on_earlier_episodes():
    task, policy = PickPlaceTask(), make_policy("baseline")
    alone = _record(task, policy, PROBE)
    for oid in BEFORE:
        _record(task, policy, oid)
    after = _record(task, policy, PROBE)
    again = _record(task, policy, PROBE)
    assert after == alone and again == alone
    assert alone["final_object_position_m"] is not None  # the fingerprint is really there
    task.scene.close()


def test_gym_episode_bit_identical_after_other_episodes():
    import gymnasium as gym

    import envs  # noqa: F401  (registers the env)

    env = gym.make("multifinger/SoftGrasp-v0", mode="test", object_ids=[PROBE, 10])
    actions = np.random.default_rng(5).uniform(-1, 1, (50, 6)).astype(np.float32)

    def run(object_id: int, seed: int) -> list[np.ndarray]:
        obs, _ = env.reset(seed=seed, options={"object_id": object_id})
        seen = [obs]
        for a in actions:
            obs, _, term, trunc, info = env.step(a)
            seen.append(obs)
            if term or trunc:
                break
        seen.append(np.array([info["lift_height_m"], float(info["success"])]))
        return seen

    first = run(PROBE, 3)
    run(10, 4)
    second = run(PROBE, 3)
    assert len(first) == len(second)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    env.close()


def _explode_in_place(task):
    """Make the task's scripted place diverge (the object flung out of the workspace); returns the real place."""
    original_place = task.place

    def exploding_place():
        pb.resetBaseVelocity(task.scene.object_body, [500.0, 0.0, 50.0], [0, 0, 0], physicsClientId=task.scene.client)
        task.scene.advance(0.05)
        return original_place()

    task.place = exploding_place
    return original_place


def test_divergence_in_the_scripted_place_is_recorded_and_the_next_episode_is_clean():
    task, policy = PickPlaceTask(), make_policy("baseline")
    clean = _record(task, policy, PROBE)
    original_place = _explode_in_place(task)
    broken = _record(task, policy, 10)
    assert broken["reason"] == PHYSICS_ERROR and not broken["success"]
    assert broken["error"]  # the divergence message
    task.place = original_place
    assert _record(task, policy, PROBE) == clean
    task.scene.close()


def test_divergence_in_the_place_ends_the_env_episode():
    import gymnasium as gym

    import envs  # noqa: F401

    env = gym.make("multifinger/SoftGrasp-v0", mode="test", object_ids=[PROBE])
    env.reset(seed=0)
    task = env.unwrapped.driver.task
    original_place = _explode_in_place(task)
    with pytest.warns(RuntimeWarning, match="physics divergence"):
        for _ in range(60):
            _, reward, term, trunc, info = env.step(np.zeros(6, np.float32))
            if term or trunc:
                break
    assert term and info["reason"] == PHYSICS_ERROR and info["error"] and reward == 0.0
    task.place = original_place
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))
    env.close()


# ------------------------------------------------------------------ the four conditions, every policy
def _read(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _kill_and_resume(spec_args: list[str], out: Path, kill_after: list[int], env: dict) -> None:
    """Run ``multifinger evaluate`` and SIGKILL it once ``kill_after[i]`` records exist, then resume to the end."""
    cmd = [sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())", "evaluate", *spec_args,
           "--out", str(out)]
    for n in kill_after:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        ep = out / "episodes.jsonl"
        deadline = time.time() + 600
        while time.time() < deadline and proc.poll() is None:
            if ep.exists() and ep.read_text().count("\n") >= n:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["baseline", "random", "sac"])
def test_same_records_fresh_after_others_two_workers_and_killed(policy, tmp_path):
    """(a) each episode first in a fresh process, (b) after other episodes in one process, (c) inside a
    2-worker evaluation, (d) in an evaluation killed at random moments and resumed: identical records."""
    n_objects = 10
    kw: dict = {}
    env = dict(os.environ)
    if policy == "sac":  # a learned checkpoint: a short training run of the paper's SAC
        run = tmp_path / "sac"
        subprocess.run([sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())", "train",
                        "--algo", "sac", "--steps", "150", "--out", str(run)], cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        kw = {"checkpoint": str(run / "final.pt")}
    spec = EvalSpec(policy=policy, repeats=1, limit=n_objects, policy_kwargs=kw)
    # (c) a 2-worker evaluation
    evaluate(spec, tmp_path / "w2", workers=2, progress=False)
    two = _read(tmp_path / "w2" / "episodes.jsonl")
    ids = [(r["object_id"], r["repeat"]) for r in two]
    assert len(ids) == n_objects
    # (a) every episode in a fresh process
    fresh = _fresh_process_records(policy, ids, kw)
    # (b) one process, after other episodes, in reverse order
    task, pol = PickPlaceTask(), make_policy(policy, **kw)
    _record(task, pol, 990)
    after = {(r["object_id"], r["repeat"]): r for r in (_record(task, pol, o, rep) for o, rep in reversed(ids))}
    task.scene.close()
    # (d) killed at random moments and resumed
    rng = np.random.default_rng(1)
    kills = sorted(int(k) for k in rng.choice(np.arange(1, n_objects), size=3, replace=False))
    args = ["--policy", policy, "--repeats", "1", "--limit", str(n_objects)]
    if kw:
        args += ["--checkpoint", kw["checkpoint"]]
    _kill_and_resume(args, tmp_path / "killed", kills, env)
    killed = _read(tmp_path / "killed" / "episodes.jsonl")
    assert fresh == two
    assert [after[i] for i in ids] == two
    assert killed == two  # same records, none lost or counted twice, same order
    # the file itself: a 2-worker run writes byte for byte what the killed-and-resumed run wrote
    assert (tmp_path / "w2" / "episodes.jsonl").read_bytes() == (tmp_path / "killed" / "episodes.jsonl").read_bytes()


def test_more_repetitions_extend_a_folder_with_the_same_episodes(tmp_path):
    one = EvalSpec(policy="baseline", repeats=1, limit=2, planner="geometric")
    two = EvalSpec(policy="baseline", repeats=2, limit=2, planner="geometric")
    s1 = evaluate(one, tmp_path / "grown", progress=False)
    s2 = evaluate(two, tmp_path / "grown", progress=False)
    evaluate(two, tmp_path / "direct", progress=False)
    assert (s1["episodes"], s2["episodes"]) == (2, 4)
    assert _read(tmp_path / "grown" / "episodes.jsonl") == _read(tmp_path / "direct" / "episodes.jsonl")
    assert evaluate(one, tmp_path / "grown", progress=False)["episodes"] == 2  # a summary of what was asked
    with pytest.raises(ValueError, match="different evaluation"):
        evaluate(EvalSpec(policy="random", repeats=1, limit=2, planner="geometric"), tmp_path / "grown", progress=False)


def test_recycled_workers_write_the_same_records(tmp_path, monkeypatch):
    """A long evaluation runs in worker processes replaced every RECYCLE_EPISODES episodes (Bullet's solver keeps
    memory that only a process's end returns): the records are those of one process running them all."""
    import agents.evaluation as evaluation

    spec = EvalSpec(policy="baseline", repeats=1, limit=5, planner="geometric")
    evaluate(spec, tmp_path / "one", workers=1, progress=False)  # 5 ≤ 200: played in this process
    monkeypatch.setattr(evaluation, "RECYCLE_EPISODES", 2)
    evaluate(spec, tmp_path / "recycled", workers=1, progress=False)  # 5 > 2: a worker per 2 episodes
    assert _read(tmp_path / "recycled" / "episodes.jsonl") == _read(tmp_path / "one" / "episodes.jsonl")
    pids = [r["worker_pid"] for r in _read(tmp_path / "recycled" / "timings.jsonl")]
    assert len(set(pids)) == 3 and pids[0] == pids[1] != pids[2] == pids[3] != pids[4], pids
    assert {r["worker_pid"] for r in _read(tmp_path / "one" / "timings.jsonl")} == {os.getpid()}


def test_a_worker_that_cannot_start_fails_the_run_instead_of_restarting(tmp_path):
    """A worker whose runner cannot be built (here: the checkpoint is gone) fails the evaluation with that error;
    built in a pool's initializer, the error was printed and the worker replaced forever (the run never ended)."""
    code = ("import sys; from agents.evaluation import EvalSpec, _local_results; "
            "spec = EvalSpec(policy='sac', repeats=1, limit=3, planner='geometric', "
            "policy_kwargs={'checkpoint': sys.argv[1]}); "
            "list(_local_results(spec, [(0, 0, 1), (1, 0, 2), (2, 0, 3)], workers=2))")
    try:
        res = subprocess.run([sys.executable, "-c", code, str(tmp_path / "gone.pt")], cwd=ROOT, capture_output=True,
                             text=True, timeout=180)
    except subprocess.TimeoutExpired:
        pytest.fail("the evaluation did not end after its workers failed to start")
    assert res.returncode != 0
    assert res.stderr.strip().splitlines()[-1].startswith("agents.common.CheckpointError: checkpoint ")
    assert "SpawnPoolWorker" not in res.stderr, res.stderr[-2000:]  # no worker died and was replaced
