"""scripts/soak.py: the verdict's thresholds, the /proc read-outs, the reset timer, and a tiny real run."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import soak  # noqa: E402


def test_verdict_thresholds_by_hand():
    assert soak.verdict(49.9, 0, 1.0, 1.5) == []  # just under 50 MB, no new fd, exactly 1.5× is allowed
    assert soak.verdict(10.0, -2, 0.4, 0.2) == []  # fewer fds and faster resets are fine
    (rss,) = soak.verdict(50.0, 0, 1.0, 1.0)
    assert "50.0 MB" in rss
    (fds,) = soak.verdict(0.0, 1, 1.0, 1.0)
    assert "grew by 1" in fds
    (reset,) = soak.verdict(0.0, 0, 0.2, 0.3001)
    assert "0.2000 s to 0.3001 s" in reset
    assert len(soak.verdict(120.0, 3, 0.1, 1.0)) == 3


def test_main_exit_status_follows_the_verdict(monkeypatch, tmp_path, capsys):
    def fake(problems):
        return lambda *a, **k: {"summary": {"episodes": 4, "problems": problems}, "checkpoints": [{"episodes": 4}]}

    monkeypatch.setattr(soak, "soak", fake([]))
    assert soak.main(["--episodes", "4", "--warmup", "2", "--out", str(tmp_path / "s.json")]) == 0
    assert json.loads((tmp_path / "s.json").read_text())["checkpoints"] == [{"episodes": 4}]
    monkeypatch.setattr(soak, "soak", fake(["open file descriptors grew by 1 (expected none)"]))
    assert soak.main(["--episodes", "4", "--warmup", "2"]) == 1
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["problems"]


_READOUTS = """
import sys
sys.path.insert(0, sys.argv[1])
import soak
before_mb, before_fds = soak.rss_mb(), soak.open_fds()
block = bytearray(64 * 2**20)
block[::4096] = b"x" * len(block[::4096])  # touch every page so that it becomes resident
files = [open(f"{sys.argv[2]}/f{i}", "w") for i in range(5)]
grew_mb, new_fds = soak.rss_mb() - before_mb, soak.open_fds() - before_fds
for f in files:
    f.close()
print(grew_mb, new_fds, soak.open_fds() - before_fds)
"""


def test_proc_readouts_see_an_allocation_and_open_files(tmp_path):
    """In a fresh interpreter (in the test process, garbage of earlier tests freed meanwhile would offset the
    allocation): 64 MB touched and five files opened show up in the read-outs, and closing the files takes
    them off again."""
    out = subprocess.run([sys.executable, "-c", _READOUTS, str(ROOT / "scripts"), str(tmp_path)], check=True,
                         capture_output=True, text=True).stdout.split()
    grew_mb, new_fds, after_close = float(out[0]), int(out[1]), int(out[2])
    assert 60 < grew_mb < 72  # 64 MiB of pages, give or take the interpreter's own small allocations
    assert new_fds == 5 and after_close == 0


def test_reset_timer_wraps_the_instance_and_counts_cpu_time():
    class Task:
        def reset(self, object_id, seed=None):
            if seed is None:  # waiting costs no CPU time
                time.sleep(0.05)
            else:  # computing does
                t0 = time.process_time()
                while time.process_time() - t0 < 0.03:
                    pass
            return object_id, seed

    task = Task()
    timer = soak.ResetTimer(task)
    assert task.reset(3, seed=7) == (3, 7) and task.reset(4) == (4, None)
    busy, idle = timer.durations_s
    assert 0.025 < busy < 1.0 and idle < 0.01


@pytest.mark.parametrize("argv, expected", [
    (["--episodes", "3", "--warmup", "2"], "--episodes must be at least --warmup + 2 = 4"),
    (["--every", "0"], "--every must be >= 1 episode, got 0"),
    (["--warmup", "0"], "--warmup must be >= 1 episode, got 0"),
    (["--out", "soak.txt"], "--out must name a .json file, got 'soak.txt'"),
])
def test_bad_arguments_end_in_one_line(argv, expected):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "soak.py"), *argv], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and expected in r.stderr.strip().splitlines()[-1]


def test_tiny_soak_reports_every_field(tmp_path):
    out = tmp_path / "soak.json"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "soak.py"), "--episodes", "6", "--warmup", "2",
                        "--every", "2", "--planner", "geometric", "--out", str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == (1 if summary["problems"] else 0), r.stderr
    saved = json.loads(out.read_text())
    assert saved["summary"] == summary
    assert [c["episodes"] for c in saved["checkpoints"]] == [2, 4, 6]
    assert summary["episodes"] == 6 and summary["planner"] == "geometric" and summary["window_episodes"] == 2
    last, warm = saved["checkpoints"][-1], saved["checkpoints"][0]
    assert summary["rss_growth_mb"] == pytest.approx(last["rss_mb"] - warm["rss_mb"], abs=0.011)
    assert summary["fd_growth"] == last["fds"] - warm["fds"]
    assert summary["first_window_reset_s"] > 0 and summary["last_window_reset_s"] > 0
    assert summary["wall_s"] > 0 and set(summary["success"]) == {"random", "baseline"}
    assert summary["problems"] == soak.verdict(summary["rss_growth_mb"], summary["fd_growth"],
                                               summary["first_window_reset_s"], summary["last_window_reset_s"])
