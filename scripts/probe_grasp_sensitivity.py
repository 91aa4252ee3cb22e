"""How sensitive is a grasp's outcome to a sub-millimetre change of the object's pose?

The grasp ceiling counts an episode as won when *any* variant of the grid wins it.  If an open-loop grasp's
outcome flips when the settled object is moved by a fraction of a millimetre — far less than the wrist
camera resolves — then much of that ceiling is the luck of the episode, and no policy, however it picks the
grasp from what it sees, can reach it.  This probe measures that directly.

It runs one grasp of the ceiling's grid (``--variant``) on the protocol's episodes of a split, once as the
protocol runs them (the reference) and once for each perturbation: after the object has settled, and
before the wrist camera's image, the object is moved

* ``--shifts-mm D ...``: by ``D`` mm along the table in a direction drawn from the episode's seed (``0``
  teleports it onto its own pose: the geometry is unchanged and only the solver's contact state is reset);
* ``--yaws-deg A ...``: by ``A`` degrees about the vertical through its base frame's origin;

then the episode goes on unchanged (plan, grasp, scripted place, judgement).  For each perturbation it prints
the success rate, the share of episodes whose outcome differs from the reference (*flips*, 95 % bootstrap CI
over objects), the paired difference from the reference, and the share of episodes that the reference or
the perturbed run wins (a two-member "ceiling" made of one grasp and a jitter); finally the share that any
of the runs wins.  The records (one folder per run, in the evaluator's format) and ``summary.json`` go to
``--out``; runs whose records exist there are read again, not rerun.  The last line is one JSON object (the
summary).

    python scripts/probe_grasp_sensitivity.py --split test --limit 50 --variant F0.4_2s_grasp1 \\
        --set scene.gripper.joint_speed_radps=3.0 --workers 2 --out runs/grasp-sensitivity/test-js3
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from multifinger.stats import (  # noqa: E402
    best_of, bootstrap_ci, fmt_ci, fmt_diff, fmt_pct, mean_success, paired_diff, success_table)

_RUNNER: dict = {}


def perturbations(shifts_mm: list[float], yaws_deg: list[float]) -> list[tuple[str, float]]:
    """The perturbed runs, in order: ``("shift_mm", D)`` and ``("yaw_deg", A)``."""
    return [("shift_mm", float(d)) for d in shifts_mm] + [("yaw_deg", float(a)) for a in yaws_deg]


def run_name(p: tuple[str, float] | None) -> str:
    """The folder name of a run: ``reference`` or e.g. ``shift_mm=0.1``."""
    return "reference" if p is None else f"{p[0]}={p[1]:g}"


def move_object(scene, kind: str, amount: float, seed: int) -> None:
    """Move the settled object of ``scene`` by ``amount`` (``kind`` ``shift_mm`` or ``yaw_deg``), the shift's
    direction drawn from ``seed``; its pose there becomes the episode's initial object state."""
    import pybullet as pb

    body, cid = scene.object_body, scene.client
    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
    pos = np.array(pos)
    if kind == "shift_mm":
        theta = np.random.default_rng([seed, 7]).uniform(-math.pi, math.pi)
        pos[:2] += 1e-3 * amount * np.array([math.cos(theta), math.sin(theta)])
    else:  # a turn about the vertical through the base's origin
        turn = pb.getQuaternionFromEuler([0.0, 0.0, math.radians(amount)])
        orn = pb.multiplyTransforms([0, 0, 0], turn, [0, 0, 0], orn)[1]
    pb.resetBasePositionAndOrientation(body, pos.tolist(), orn, physicsClientId=cid)
    scene.initial_object_state = scene.object_state()


def _episode(job: tuple[dict, tuple[str, float] | None, int, int, int]) -> dict:
    """One episode of ``spec`` (built once per process) with the perturbation ``p`` (``None``: the reference)."""
    from agents.evaluation import EvalSpec, episode_runner, run_episode

    spec, p, object_id, repeat, seed = job
    if "task" not in _RUNNER:
        _RUNNER["task"], _RUNNER["policy"] = episode_runner(EvalSpec(**spec))
        _RUNNER["reset"] = _RUNNER["task"].scene.reset
    task, reset = _RUNNER["task"], _RUNNER["reset"]

    def perturbed_reset(entry, seed=None):
        state = reset(entry, seed=seed)
        if p is None:
            return state
        move_object(task.scene, p[0], p[1], seed)
        return task.scene.initial_object_state

    task.scene.reset = perturbed_reset
    rec = run_episode(task, _RUNNER["policy"], object_id, repeat, seed)
    rec.pop("duration_s")
    rec.pop("transition", None)
    rec.pop("transitions", None)
    return rec


def collect(spec, runs: list[tuple[str, float] | None], out: Path, workers: int) -> dict[str, list[dict]]:
    """The records of every run (read from ``out`` where a run's file exists, else run and written there)."""
    from dataclasses import asdict

    from agents.evaluation import episode_seed
    from multifinger.atomic import atomic_write_text
    from multifinger.objects import load_split

    entries = load_split(spec.split)[: spec.limit]
    records: dict[str, list[dict]] = {}
    for p in runs:
        path = out / run_name(p) / "episodes.jsonl"
        if path.is_file():
            records[run_name(p)] = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            continue
        jobs = [(asdict(spec), p, e.object_id, r, episode_seed(spec.base_seed, r, e.object_id))
                for r in range(spec.repeats) for e in entries]
        if workers > 1:
            with get_context("spawn").Pool(workers) as pool:
                recs = pool.map(_episode, jobs, chunksize=1)
        else:
            recs = [_episode(j) for j in jobs]
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in recs))
        records[run_name(p)] = recs
        print(f"{run_name(p)}: {sum(r['success'] for r in recs)} of {len(recs)} succeed", file=sys.stderr)
    return records


def flips(a: list[dict], b: list[dict]) -> np.ndarray:
    """Objects × repeats: 1 where the outcome of ``a`` and ``b`` differ (the tables' shared layout)."""
    ta, tb = success_table(a), success_table(b)
    assert ta.object_ids == tb.object_ids and ta.columns == tb.columns, "runs on different episodes"
    return (ta.success != tb.success).astype(float)


def analyse(records: dict[str, list[dict]]) -> dict:
    """Success, flips, paired difference and two-member ceiling of each perturbed run against the reference."""
    ref = records["reference"]
    ref_table = success_table(ref)
    out = {"episodes": len(ref), "objects": len(ref_table.object_ids),
           "reference": mean_success(ref), "runs": {}}
    for name, recs in records.items():
        if name == "reference":
            continue
        f = flips(ref, recs)
        pair = best_of([ref, recs])
        d = paired_diff(success_table(recs), ref_table)
        out["runs"][name] = {"success": mean_success(recs), "flips": float(f.mean()),
                             "flips_ci": list(bootstrap_ci(f)), "minus_reference": d,
                             "reference_or_this": mean_success(pair)}
    out["any_run"] = mean_success(best_of(list(records.values())))
    return out


def print_table(s: dict) -> None:
    print(f"reference: {fmt_pct(s['reference'])} success on {s['episodes']} episodes ({s['objects']} objects)")
    print(f"{'run':16s} {'success':>8s} {'flips':>7s} {'flips 95% CI':>16s} {'- reference':>24s} {'ref or this':>11s}")
    for name, r in s["runs"].items():
        print(f"{name:16s} {fmt_pct(r['success']):>8s} {fmt_pct(r['flips']):>7s} {fmt_ci(r['flips_ci']):>16s} "
              f"{fmt_diff(r['minus_reference']):>24s} {fmt_pct(r['reference_or_this']):>11s}")
    print(f"any run succeeds: {fmt_pct(s['any_run'])}")


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, run (or read) the reference and the perturbed runs, print the table and one JSON line."""
    from agents.ceiling import add_variant_arguments, variant_spec_from_arguments
    from multifinger.atomic import atomic_write_json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_variant_arguments(p, variant="F0.4_2s_grasp1", split="test", repeats=1, limit=50)
    p.add_argument("--shifts-mm", type=float, nargs="*", default=[0.0, 0.1, 1.0])
    p.add_argument("--yaws-deg", type=float, nargs="*", default=[0.5])
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/grasp-sensitivity"), help="one folder of records per run")
    a = p.parse_args(argv)
    if a.workers < 1:
        p.error(f"--workers must be >= 1, got {a.workers}")
    bad = [v for v in a.shifts_mm + a.yaws_deg if not (math.isfinite(v) and v >= 0)]
    if bad:
        p.error(f"--shifts-mm and --yaws-deg take finite amounts >= 0, got {bad[0]}")
    if a.out.exists() and not a.out.is_dir():
        p.error(f"--out {a.out}: exists and is not a folder")
    spec, setup = variant_spec_from_arguments(p, a)
    meta = a.out / "meta.json"
    if meta.is_file() and json.loads(meta.read_text()) != setup:
        p.error(f"--out {a.out}: holds a run of other settings ({meta}); choose another folder")
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(meta, setup)
    records = collect(spec, [None] + perturbations(a.shifts_mm, a.yaws_deg), a.out, a.workers)
    s = setup | analyse(records)
    atomic_write_json(a.out / "summary.json", s)
    print_table(s)
    print(json.dumps(s))


if __name__ == "__main__":
    main()
