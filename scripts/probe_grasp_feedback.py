"""Do the fingers' curvature and torsion tell whether a grasp will hold, before the outcome is seen?

Runs one open-loop grasp of the ceiling's grid (``--variant``, default F0.4_reach6_2s) on the protocol's
episodes of a split, and reads each finger's κ and τ (Eq. 1–4) at two moments of the grasp phase: when the
fingers have closed (just before the lift) and at the end of the lift (just before the scripted carry).  A
closed-loop policy can only do better than a constant grasp if what it observes predicts the outcome, so the
script fits a ridge-regularised logistic regression of each outcome on those 80 read-outs, with folds that
keep every object's episodes together (the fit never sees the object it predicts), and prints the
cross-validated area under the ROC curve (0.5 = no information, 1 = perfect):

* after the close → lifted (the object at the freeze height after the lift);
* after the close → success of the whole episode;
* after the lift, among lifted episodes → success rather than a drop or a miss of the target.

    python scripts/probe_grasp_feedback.py --split train --repeats 2 --set scene.gripper.joint_speed_radps=3.0

The readings are written to ``--out`` (``--readings FILE`` analyses them again without running). The
decision's own observation (the full layout, before the grasp) is fitted the same way as a control: what
a per-episode policy could already know.  The last line is one JSON object (``auc_*``, episode counts,
the base rates).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from multifinger.stats import roc_auc  # noqa: E402


def ridge_logistic(x: np.ndarray, y: np.ndarray, l2: float, iters: int = 300) -> np.ndarray:
    """Weights (bias last) of a logistic regression with an L2 penalty, by Newton's method on standardised inputs."""
    xb = np.hstack([x, np.ones((len(x), 1))])
    w = np.zeros(xb.shape[1])
    pen = np.full(xb.shape[1], l2)
    pen[-1] = 0.0  # the bias is not penalised
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-xb @ w))
        grad = xb.T @ (p - y) + pen * w
        hess = (xb * (p * (1 - p))[:, None]).T @ xb + np.diag(pen) + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    return w


def grouped_cv_auc(x: np.ndarray, y: np.ndarray, groups: np.ndarray, folds: int = 5, l2: float = 10.0) -> float:
    """Cross-validated AUC of :func:`ridge_logistic`, every group (object) in exactly one test fold: the mean over
    the folds of the AUC within each fold (pooling the folds' scores would let the fits' different intercepts
    rank one fold against another, which biases an uninformative reading below one half)."""
    ids = np.unique(groups)
    rng = np.random.default_rng(0)
    fold_of = dict(zip(rng.permutation(ids), np.arange(len(ids)) % folds))
    fold = np.array([fold_of[g] for g in groups])
    aucs = []
    for k in range(folds):
        tr, te = fold != k, fold == k
        if len(np.unique(y[tr])) < 2 or len(np.unique(y[te])) < 2:
            continue
        mu, sd = x[tr].mean(0), x[tr].std(0) + 1e-9
        w = ridge_logistic((x[tr] - mu) / sd, y[tr].astype(float), l2)
        aucs.append(roc_auc(((x[te] - mu) / sd) @ w[:-1], y[te]))
    return float(np.mean(aucs)) if aucs else float("nan")


def analyse(rows: list[dict]) -> dict:
    """The AUCs of the readings of ``rows`` (as :func:`collect` returns them)."""
    groups = np.array([r["object_id"] for r in rows])
    before, closed = np.array([r["before"] for r in rows]), np.array([r["closed"] for r in rows])
    lifted = np.array([r["lifted"] for r in rows])
    held, success = np.array([r["held"] for r in rows], int), np.array([r["success"] for r in rows], int)
    both = np.hstack([before, closed])
    out = {"episodes": len(rows), "objects": int(len(np.unique(groups))), "held_rate": float(held.mean()),
           "success_rate": float(success.mean()),
           "auc_before_to_held": grouped_cv_auc(before, held, groups),
           "auc_closed_to_held": grouped_cv_auc(closed, held, groups),
           "auc_before_and_closed_to_held": grouped_cv_auc(both, held, groups),
           "auc_before_to_success": grouped_cv_auc(before, success, groups),
           "auc_closed_to_success": grouped_cv_auc(closed, success, groups)}
    m = held == 1
    out["held_episodes"] = int(m.sum())
    out["success_given_held"] = float(success[m].mean()) if m.any() else float("nan")
    enough = m.sum() > 10
    out["auc_before_to_success_given_held"] = grouped_cv_auc(before[m], success[m], groups[m]) if enough else float("nan")
    out["auc_lifted_to_success_given_held"] = grouped_cv_auc(lifted[m], success[m], groups[m]) if enough else float("nan")
    return out


def collect(spec, progress: bool = True) -> list[dict]:
    """Run ``spec``'s episodes; per episode the decision's observation (``before``), the κ and τ read-outs when
    the fingers have closed (``closed``) and after the lift (``lifted``), and the outcome."""
    from agents.evaluation import episode_runner, episode_seed, run_episode
    from multifinger.objects import load_split

    task, policy = episode_runner(spec)
    moves, grasp = task.scene.move_wrist, policy.grasp
    snap: dict = {}

    def reading() -> list[float]:
        k, t = task.scene.curvature_torsion()
        return np.concatenate([np.ravel(k), np.ravel(t)]).tolist()

    def move_wrist(*args, **kw):  # the grasp phase's third move is the lift: read the closed fingers before it
        snap["moves"] = snap.get("moves", 0) + 1
        if snap["moves"] == 3:
            snap["closed"] = reading()
        return moves(*args, **kw)

    def grasp_then_read(t, rng):
        snap.clear()
        snap["before"] = [float(v) for v in t.observation()]
        task.scene.move_wrist = move_wrist
        try:
            grasp(t, rng)
        finally:
            task.scene.move_wrist = moves
        snap["lifted"], snap["held"] = reading(), bool(t.lifted_to_freeze())

    policy.grasp = grasp_then_read
    rows = []
    try:
        for r in range(spec.repeats):
            for e in load_split(spec.split)[: spec.limit]:
                rec = run_episode(task, policy, e.object_id, r, episode_seed(spec.base_seed, r, e.object_id))
                if "lifted" not in snap:  # a divergence before the end of the lift: nothing to read
                    continue
                rows.append({"object_id": e.object_id, "repeat": r, "before": snap["before"], "closed": snap["closed"],
                             "lifted": snap["lifted"], "held": snap["held"], "success": rec["success"],
                             "reason": rec["reason"]})
                if progress:
                    print(f"object {e.object_id} repeat {r}: {rec['reason']}", file=sys.stderr)
    finally:
        task.scene.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, run the episodes (or read earlier readings), print the AUCs and one JSON line."""
    from agents.ceiling import add_variant_arguments, variant_spec_from_arguments
    from multifinger.atomic import atomic_write_json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_variant_arguments(p, variant="F0.4_reach6_2s", split="train", repeats=2, limit=None)
    p.add_argument("--out", type=Path, default=Path("runs/grasp-feedback.json"), help="where the readings are written")
    p.add_argument("--readings", type=Path, default=None, help="analyse the readings of an earlier run instead")
    a = p.parse_args(argv)
    if a.readings is not None:
        if not a.readings.is_file():
            p.error(f"--readings {a.readings}: no such file")
        data = json.loads(a.readings.read_text())
    else:
        spec, setup = variant_spec_from_arguments(p, a)
        data = setup | {"rows": collect(spec)}
        atomic_write_json(a.out, data, indent=None)
    out = {k: data[k] for k in ("variant", "split", "repeats", "limit", "settings")} | analyse(data["rows"])
    for k, v in out.items():
        print(f"{k:36s} {v}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
