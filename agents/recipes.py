"""Run orchestration shared by the recipes in ``scripts/``: training processes a few at a time, result copies."""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

EVAL_FILES = ("episodes.jsonl", "timings.jsonl", "summary.json", "meta.json")  # an evaluation's small files
TRAIN_FILES = ("train.csv", "summary.json", "config.json", "events.csv")  # a training run's small files


def protocol_suffix(limit: int | None, repeats: int) -> str:
    """Folder-name suffix of a protocol other than the paper's (all test objects × 5): ``_l<limit>_r<repeats>``."""
    return "" if limit is None and repeats == 5 else f"_l{limit}_r{repeats}"


def run_jobs(jobs: Sequence[tuple[str, list[str], Path]], parallel: int, cwd: Path, poll_s: float = 5.0) -> None:
    """Run ``(label, command, log file)`` jobs in ``cwd``, ``parallel`` at a time; stop at the first failure."""
    if parallel < 1:
        raise ValueError(f"parallel must be >= 1 job, got {parallel}")
    pending, running = list(jobs), []
    while pending or running:
        while pending and len(running) < parallel:
            label, cmd, log = pending.pop(0)
            log.parent.mkdir(parents=True, exist_ok=True)
            fh = open(log, "a")
            print(f"[train] {label}: start  log {log}\n        {' '.join(cmd)}", flush=True)
            running.append((label, subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=cwd), fh, log))
        time.sleep(poll_s)
        for item in list(running):
            label, p, fh, log = item
            if p.poll() is not None:
                fh.close()
                running.remove(item)
                print(f"[train] {label}: exit {p.returncode}", flush=True)
                if p.returncode != 0:
                    raise SystemExit(f"training {label} failed; see {log}")


def copy_files(src: Path, dst: Path, names: Sequence[str]) -> None:
    """Copy the files ``names`` that exist in ``src`` into ``dst`` (created)."""
    dst.mkdir(parents=True, exist_ok=True)
    for name in names:
        if (src / name).exists():
            shutil.copy2(src / name, dst / name)
