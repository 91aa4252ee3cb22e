"""The baseline and a paper-settings SAC checkpoint give the per-episode records that the code gave before its
redesign (one trainer loop, one protocol episode, action maps, observation layout), on the same 10 episodes.

The reference records in tests/data/regression/ were written by the code just before the redesign (commit
51bc80e, run from a git worktree) on an AVX2-only AMD EPYC, the machine type the tests run on; records are
identical on one CPU type only (docs/results/reproducibility.md, "One kind of CPU"), so on a CPU with
AVX-512 the test is skipped.  To write them on another machine type: ``git worktree add /tmp/pre 51bc80e``,
then in /tmp/pre ``python -m agents.cli evaluate --policy baseline --repeats 1 --limit 10 --out OUT`` (and the
same with ``--policy sac --checkpoint tests/data/regression/sac_paper_1500steps.pt`` of this tree).  The
checkpoint is a 1,500-step SAC run with the paper's settings, stripped to its actor.  Each policy runs in a
fresh process, as a user's evaluation would.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "regression"


def _has_avx512() -> bool:
    try:
        return " avx512f" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(_has_avx512(), reason="the reference records were written on a CPU without AVX-512")
@pytest.mark.parametrize("policy, reference", [("baseline", "baseline_10.jsonl"), ("sac", "sac_10.jsonl")])
def test_same_records_as_before_the_redesign(policy, reference, tmp_path):
    cmd = [sys.executable, "-m", "agents.cli", "evaluate", "--policy", policy, "--repeats", "1", "--limit", "10",
           "--out", str(tmp_path / "eval")]
    if policy == "sac":
        cmd += ["--checkpoint", str(DATA / "sac_paper_1500steps.pt")]
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    new = [json.loads(line) for line in (tmp_path / "eval" / "episodes.jsonl").read_text().splitlines()]
    old = [json.loads(line) for line in (DATA / reference).read_text().splitlines()]
    assert len(new) == len(old) == 10
    assert new == old
