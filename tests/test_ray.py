"""Ray as an optional runner (agents/distributed.py, agents/sweep.py): the same files as a local run, and one clear line without it.

The evaluation and the sweep run on a Ray instance started on this machine (two CPUs); their outputs are compared
with the same work done locally.
"""

from __future__ import annotations

import sys

import pytest

ray = pytest.importorskip("ray")

from agents.cli import main  # noqa: E402
from agents.distributed import RAY_EXTRA  # noqa: E402
from agents.sweep import sweep  # noqa: E402
from agents.evaluation import EvalSpec, evaluate, in_job_order  # noqa: E402

TINY_SAC = """\
algo: sac
total_steps: 100
learning_starts: 50
batch_size: 16
checkpoint_every: 50
task: {planner: geometric, max_steps: 25}
"""


@pytest.fixture(scope="module")
def local_ray(request):
    """A Ray instance on this machine for the module's tests, shut down after them."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    request.addfinalizer(ray.shutdown)
    return ray


def _run(argv: list, capsys) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of ``multifinger *argv``."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # the parser's own exits
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_records_arriving_out_of_order_are_written_in_job_order():
    arrived = [(2, {"i": 2}), (0, {"i": 0}), (3, {"i": 3}), (1, {"i": 1})]
    assert [r["i"] for r in in_job_order(arrived)] == [0, 1, 2, 3]
    with pytest.raises(RuntimeError, match="without episode 1"):
        list(in_job_order([(0, {}), (2, {})]))


@pytest.mark.slow
def test_ray_evaluation_writes_the_local_records_byte_for_byte(local_ray, tmp_path, capsys):
    """A 4-episode evaluation as Ray tasks (through the command line) and in this process: the same file; an
    evaluation extended on Ray (2 objects, then 4) too, as after an interruption."""
    spec = EvalSpec(policy="baseline", repeats=1, limit=4, planner="geometric")
    evaluate(spec, tmp_path / "local", workers=1, progress=False)
    code, out, err = _run(["evaluate", "--policy", "baseline", "--repeats", "1", "--limit", "4", "--planner",
                           "geometric", "--ray", "local", "--out", tmp_path / "ray"], capsys)
    assert code == 0, err
    local = (tmp_path / "local" / "episodes.jsonl").read_bytes()
    assert local.count(b"\n") == 4
    assert (tmp_path / "ray" / "episodes.jsonl").read_bytes() == local
    evaluate(EvalSpec(policy="baseline", repeats=1, limit=2, planner="geometric"), tmp_path / "grown",
             progress=False, ray_address="local")
    summary = evaluate(spec, tmp_path / "grown", progress=False, ray_address="local")
    assert summary["episodes"] == 4 and summary["workers"] == 2  # the Ray instance's CPUs
    assert (tmp_path / "grown" / "episodes.jsonl").read_bytes() == local


@pytest.mark.slow
def test_ray_sweep_trains_the_local_networks(local_ray, tmp_path, capsys):
    """One tiny SAC config, seed 0, as a Ray task and in this process: equal networks; a second sweep skips it."""
    import torch

    from agents.common import load_checkpoint

    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_SAC)
    code, out, err = _run(["sweep", "--config", config, "--seeds", "0", "--out", tmp_path / "ray", "--ray", "local"],
                          capsys)
    assert code == 0, err
    assert f"{tmp_path / 'ray' / 'tiny' / 'seed0'}: trained" in out.splitlines()  # among the workers' forwarded logs
    [result] = sweep([str(config)], [0], tmp_path / "local", echo=lambda line: None)
    assert result["status"] == "trained"
    a = load_checkpoint(tmp_path / "ray" / "tiny" / "seed0" / "final.pt")
    b = load_checkpoint(tmp_path / "local" / "tiny" / "seed0" / "final.pt")
    assert a["step"] == b["step"] == 100
    assert set(a["loss"]) == set(b["loss"])
    for key in a["loss"]:  # actor, critics, target critics, log α
        assert torch.equal(a["loss"][key], b["loss"][key]), key
    [again] = sweep([str(config)], [0], tmp_path / "local", echo=lambda line: None)
    assert again["status"] == "finished before"


def test_without_ray_installed_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    spec = EvalSpec(policy="baseline", repeats=1, limit=1, planner="geometric")
    with pytest.raises(ValueError) as exc:
        evaluate(spec, tmp_path / "api", ray_address="local")
    assert str(exc.value) == RAY_EXTRA == "--ray needs the optional extra: pip install 'multifinger[ray]'"
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY_SAC)
    for argv in (["evaluate", "--policy", "baseline", "--limit", "1", "--repeats", "1", "--ray", "local"],
                 ["sweep", "--config", config, "--seeds", "0", "--ray", "auto"]):
        code, _, err = _run([*argv, "--out", tmp_path / "cli"], capsys)
        assert code == 2 and err.strip() == f"multifinger: error: {RAY_EXTRA}", err
    assert not (tmp_path / "api").exists() and not (tmp_path / "cli").exists()  # refused before any file


@pytest.mark.parametrize("address", ["nowhere", "host:0", "host:99999", "http://host:6379"])
def test_a_bad_ray_address_is_one_line(address, tmp_path, capsys):
    code, _, err = _run(["evaluate", "--policy", "baseline", "--ray", address, "--out", tmp_path / "e"], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--ray" in lines[0] and repr(address) in lines[0], err
    assert "'local', 'auto', 'ray://HOST:PORT' or 'HOST:PORT'" in lines[0]
