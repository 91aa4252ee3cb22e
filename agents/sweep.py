"""Training sweeps: every (config file, seed) trained — and evaluated on the test protocol — into one folder each.

``multifinger sweep --config FILE [FILE ...] --seeds 0 1 2 --out DIR [--evaluate] [--ray ADDRESS]``: without
a Ray address the runs go one after another in this process; with one, each run is one Ray task
(:func:`agents.distributed.run_tasks`, a fresh worker process per run).  Training runs and evaluations are
deterministic and depend on nothing that ran before them, so where a run goes changes no result.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path

from agents import distributed


def run_folder(out: str | Path, config: str | Path, seed: int) -> Path:
    """Where a sweep trains ``config`` with ``seed``: ``out/<config file's stem>/seed<seed>`` (absolute)."""
    return Path(out).resolve() / Path(config).stem / f"seed{seed}"


def _config_path(config: str) -> str:
    """The absolute path of a config file or recipe name (``multifinger train --config``'s rule)."""
    import argparse

    from agents.train_cli import config_file

    try:
        return str(Path(config_file(str(config))).resolve())
    except argparse.ArgumentTypeError as exc:
        raise ValueError(f"config {exc}") from None


def run_config(config: str, seed: int, out: Path) -> tuple[object, bool]:
    """The run config that ``multifinger train --config config --seed seed --out out --no-progress`` builds and
    checks (with ``--resume`` where ``out`` holds a checkpoint), and whether it resumes.  A sweep prints a line
    per run, so its runs have no progress bar."""
    from agents.train_cli import build_run_config
    from agents.trainer import CHECKPOINT_NAME

    resume = (out / CHECKPOINT_NAME).exists()
    argv = ["--config", config, "--seed", str(seed), "--out", str(out), "--no-progress"]
    if resume:
        argv.append("--resume")
    return build_run_config(argv), resume


def train_run(config: str, seed: int, out: Path) -> tuple[object, str]:
    """Train ``config`` with ``seed`` into ``out`` as ``multifinger train`` would (:func:`run_config`), resuming
    its checkpoint; a finished run is left as it is.  Returns the run config and what was done (``"trained"``,
    ``"resumed"`` or ``"finished before"``)."""
    from agents.train_cli import ALGOS
    from agents.trainer import run_finished

    cfg, resume = run_config(config, seed, out)
    if run_finished(out, cfg.total_steps):
        return cfg, "finished before"
    module = importlib.import_module(ALGOS[cfg.algo].partition(":")[0])
    module.train(cfg, out, resume=resume)
    return cfg, "resumed" if resume else "trained"


def evaluate_run(out: Path, algo: str) -> dict:
    """The test protocol on ``out/final.pt`` (``multifinger evaluate --policy algo --checkpoint out/final.pt``
    with its defaults) into ``out/eval``, in this process; returns the summary (a finished one is read back)."""
    from agents.evaluation import evaluate, protocol_spec
    from agents.trainer import FINAL_NAME

    spec = protocol_spec(algo, {"checkpoint": str(out / FINAL_NAME)})
    return evaluate(spec, out / "eval", workers=1, progress=False)


def sweep_run(config: str, seed: int, out_root: str, with_evaluation: bool) -> dict:
    """One run of a sweep: train (or resume, or skip) ``config`` with ``seed`` under ``out_root``, then with
    ``with_evaluation`` evaluate it; returns ``{config, seed, out, status[, success, episodes]}``."""
    out = run_folder(out_root, config, seed)
    cfg, status = train_run(config, seed, out)
    result = {"config": config, "seed": seed, "out": str(out), "status": status}
    if with_evaluation:
        summary = evaluate_run(out, cfg.algo)
        result.update(success=summary["mean_success"], episodes=summary["episodes"])
    return result


def describe(result: dict) -> str:
    """One line of a sweep's output: the run's folder, what was done and, if evaluated, its success rate."""
    line = f"{result['out']}: {result['status']}"
    if "success" in result:
        line += f", success {100 * result['success']:.1f}% over {result['episodes']} test episodes"
    return line


def sweep(configs: Sequence[str], seeds: Sequence[int], out: str | Path, with_evaluation: bool = False,
          ray_address: str | None = None, echo=print) -> list[dict]:
    """Train every (config file, seed) into ``out/<stem>/seed<k>`` and with ``with_evaluation`` evaluate each
    ``final.pt`` into ``.../eval``; finished runs are skipped, interrupted ones resumed.

    Without ``ray_address`` the runs go one after another in this process; with it each is one Ray task (one
    CPU).  ``echo`` receives :func:`describe`'s line of each run as it finishes; the results come back in the
    order of the runs (configs, then seeds).
    """
    configs = [_config_path(c) for c in configs]
    stems = [Path(c).stem for c in configs]
    clash = sorted({s for s in stems if stems.count(s) > 1})
    if clash:
        raise ValueError(f"config files {[c for c in configs if Path(c).stem in clash]} share the name {clash[0]!r}: "
                         "their runs would share a folder; rename one")
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {list(seeds)}: expected one or more distinct seeds")
    if ray_address is not None:  # before anything is trained
        distributed.check_address(ray_address)
        distributed.import_ray()
    runs = [(c, int(s), str(Path(out).resolve()), with_evaluation) for c in configs for s in seeds]
    for config, seed, out_root, _ in runs:  # every run's config is built and checked before any is trained
        run_config(config, seed, run_folder(out_root, config, seed))
    if ray_address is None:
        results = []
        for run in runs:
            results.append(sweep_run(*run))
            echo(describe(results[-1]))
        return results
    with distributed.connect(ray_address):
        done: dict[int, dict] = {}
        for i, result in distributed.run_tasks(sweep_run, runs, max_calls=1):  # a fresh process per run
            done[i] = result
            echo(describe(result))
    return [done[i] for i in range(len(runs))]
