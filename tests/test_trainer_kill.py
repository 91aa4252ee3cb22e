"""Kill safety: a run SIGKILLed at random moments and resumed each time ends exactly as the uninterrupted run."""

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from agents.common import load_checkpoint
from agents.trainer import CHECKPOINT_NAME, FINAL_NAME

ROOT = Path(__file__).resolve().parents[1]
KILLS = 4
# one training run: 8 episodes of 25 steps, a checkpoint after each, updates from step 25
RUN = """
import sys
from multifinger.task import TaskConfig
algo, out, resume = sys.argv[1], sys.argv[2], sys.argv[3] == "resume"
kw = dict(total_steps=200, learning_starts=25, batch_size=16, checkpoint_every=25,
          task=TaskConfig(max_steps=25, planner="geometric"), progress=False)
if algo == "sac":
    from agents.sac import SACConfig as Config, train
else:
    from agents.masac import MASACConfig as Config, train
    kw["algo"] = algo
train(Config(**kw), out, resume=resume, object_ids=[0, 10, 20])
"""


def _launch(algo: str, out: Path, log: Path) -> tuple[subprocess.Popen, bool]:
    """Start the run; like the project's scripts, resume exactly when the folder holds a checkpoint."""
    resume = (out / CHECKPOINT_NAME).exists()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open(log, "ab") as fh:
        p = subprocess.Popen([sys.executable, "-c", RUN, algo, str(out), "resume" if resume else "fresh"], cwd=ROOT,
                             env=env, stdout=fh, stderr=fh)
    return p, resume


def _training_started(out: Path, since_ns: int) -> bool:
    """config.json is written once the run is built (and restored): from then on it trains."""
    try:
        return (out / "config.json").stat().st_mtime_ns >= since_ns
    except FileNotFoundError:
        return False


def _differences(a, b, path="") -> list[str]:
    if isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in _differences(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: length"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]")]
    if isinstance(a, torch.Tensor):
        return [] if a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b) else [path]
    return [] if a == b else [path]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "masac"])
def test_killed_and_resumed_run_ends_as_the_uninterrupted_one(algo, tmp_path):
    straight, killed, log = tmp_path / "straight", tmp_path / "killed", tmp_path / "log.txt"
    p, _ = _launch(algo, straight, log)
    assert p.wait(timeout=400) == 0, log.read_text()[-3000:]

    rng = random.Random(20240611)
    kills, resumes = 0, 0
    while True:
        t0 = time.time_ns()
        p, resumed = _launch(algo, killed, log)
        resumes += resumed
        if kills == KILLS:
            assert p.wait(timeout=400) == 0, log.read_text()[-3000:]
            break
        while p.poll() is None and not _training_started(killed, t0):
            time.sleep(0.05)
        try:  # a random moment within the next ~2 episodes (each ends with a checkpoint)
            p.wait(timeout=rng.uniform(0.0, 3.0))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGKILL)
            p.wait()
            kills += 1
            continue
        assert p.returncode == 0, log.read_text()[-3000:]  # finished before its kill came
        break
    assert kills >= 2 and resumes >= 1, (kills, resumes)

    assert not [f.name for f in killed.iterdir() if f.name.endswith(".tmp")]  # no half-written file left
    for name in (FINAL_NAME, CHECKPOINT_NAME):  # networks, targets, log α, Adam moments, buffer, RNGs, env RNG
        a, b = load_checkpoint(straight / name), load_checkpoint(killed / name)
        a.pop("wall_s"), b.pop("wall_s")
        assert a["step"] == 200 and not _differences(a, b), (name, _differences(a, b)[:10])
    rows = _rows(killed / "train.csv")
    assert [int(r["step"]) for r in rows] == list(range(25, 201, 25))  # every episode once, in order
    assert rows == _rows(straight / "train.csv")
