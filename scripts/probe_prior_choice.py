"""Can the prior data teach which grasp suits which object?  Cross-validated choice among the grid's variants.

The grasp ceiling's records of the train objects (every variant on the same episodes) are split by object
into ``--folds`` folds.  For each fold, an ensemble of small MLP classifiers is fitted to the other folds'
(observation, action) → success, and picks, for every held-out episode, the variant with the highest
predicted success; the score of that choice is the variant's recorded outcome.  Printed: the synergy, the
best fixed variant of the training folds, the cross-validated choice and the ceiling, on the held-out
episodes.

    python scripts/probe_prior_choice.py --ceiling runs/ceiling-train [--epochs 300]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from multifinger.stats import read_records  # noqa: E402


def load(ceiling: Path):
    """Observations [E, D], actions [E, V, 7], successes [E, V], object ids [E] and variant names."""
    names = sorted(p.name for p in (ceiling / "variants").iterdir())
    idx = {n: {(r["object_id"], r["repeat"]): r for r in read_records(ceiling / "variants" / n / "episodes.jsonl")}
           for n in names}
    keys = sorted(idx["synergy"])
    obs = np.array([idx["synergy"][k]["transition"]["observation"] for k in keys], np.float32)
    act = np.array([[idx[n][k]["transition"]["action"] for n in names] for k in keys], np.float32)
    ok = np.array([[idx[n][k]["success"] for n in names] for k in keys], np.float32)
    return obs, act, ok, np.array([k[0] for k in keys]), names


def fit(x: np.ndarray, y: np.ndarray, seed: int, members: int = 5, hidden: int = 128, epochs: int = 300):
    """An ensemble of LayerNorm MLP classifiers (BCE, AdamW with weight decay)."""
    nets = []
    for m in range(members):
        torch.manual_seed(1000 * seed + m)
        net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.LayerNorm(hidden), torch.nn.ReLU(),
                                  torch.nn.Linear(hidden, hidden), torch.nn.LayerNorm(hidden), torch.nn.ReLU(),
                                  torch.nn.Linear(hidden, 1))
        opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-3)
        tx, ty = torch.as_tensor(x), torch.as_tensor(y)
        for _ in range(epochs):
            for b in torch.randperm(len(tx)).split(128):
                loss = torch.nn.functional.binary_cross_entropy_with_logits(net(tx[b])[:, 0], ty[b])
                opt.zero_grad()
                loss.backward()
                opt.step()
        nets.append(net.eval())
    return nets


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ceiling", type=Path, default=Path("runs/ceiling-train"), help="a multifinger ceiling folder")
    p.add_argument("--folds", type=int, default=5, help="folds over the objects")
    p.add_argument("--epochs", type=int, default=300, help="passes over the training folds per classifier "
                   "(300 for one repetition of the grid; fewer for more repetitions, the same number of updates)")
    args = p.parse_args(argv)
    if args.folds < 2 or args.epochs < 1:
        p.error(f"--folds must be >= 2 and --epochs >= 1, got {args.folds} and {args.epochs}")
    if not (args.ceiling / "variants" / "synergy").is_dir():
        p.error(f"--ceiling {args.ceiling}: expected a multifinger ceiling folder (variants/synergy/ missing)")
    torch.set_num_threads(1)
    obs, act, ok, objs, names = load(args.ceiling)
    varying = obs.std(0) > 1e-6
    feats = (obs[:, varying] - obs[:, varying].mean(0)) / (obs[:, varying].std(0) + 1e-6)
    n_var = len(names)
    order = np.random.default_rng(0).permutation(np.unique(objs))
    scores = {"synergy": [], "best fixed (training folds)": [], "cross-validated choice": [], "ceiling": []}
    for f in range(args.folds):
        held = np.isin(objs, order[f::args.folds])
        x = np.concatenate([np.repeat(feats[~held], n_var, 0), act[~held].reshape(-1, act.shape[-1])], 1)
        nets = fit(x, ok[~held].reshape(-1), f, epochs=args.epochs)
        xt = torch.as_tensor(np.concatenate([np.repeat(feats[held], n_var, 0), act[held].reshape(-1, act.shape[-1])], 1))
        with torch.no_grad():
            q = torch.stack([n(xt)[:, 0] for n in nets]).mean(0).reshape(-1, n_var).numpy()
        best = int(ok[~held].mean(0).argmax())
        scores["synergy"] += list(ok[held][:, names.index("synergy")])
        scores["best fixed (training folds)"] += list(ok[held][:, best])
        scores["cross-validated choice"] += list(ok[held][np.arange(held.sum()), q.argmax(1)])
        scores["ceiling"] += list(ok[held].max(1))
    print(f"{len(objs)} episodes, {n_var} variants, {args.folds} folds over the objects")
    for k, v in scores.items():
        print(f"{k:<30}{100 * np.mean(v):6.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
