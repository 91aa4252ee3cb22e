"""How often does an exploring near-synergy policy succeed in a run's own training episodes?

Rebuilds the training env of a SAC run from its ``config.json`` (same TorchRL wrapping, mode and seed as
``multifinger train``), plays ``--episodes`` episodes with actions tanh(N(0, σ²)) per step — what an actor
zero-initialised with ``--set actor_init_log_std=log σ`` does before it learns — and prints the successes
(docs/results/sac-variants.md).

    python scripts/probe_exploration.py runs/sac/place-mode-bonus200-residual-fingers-warmup/seed0 --sigma 0.22 --episodes 20
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, play the episodes, print one JSON line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a SAC run folder holding config.json")
    p.add_argument("--sigma", type=float, default=0.22, help="pre-tanh action noise (0 = the synergy, a = 0)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if not (a.sigma >= 0 and np.isfinite(a.sigma)) or a.episodes < 1:
        raise SystemExit(f"--sigma must be finite and >= 0 and --episodes >= 1, got {a.sigma}, {a.episodes}")
    import torch
    from torchrl.envs.utils import step_mdp

    from agents.common import config_from_dict
    from agents.sac import SACConfig, make_env

    cfg = config_from_dict(SACConfig, json.loads((a.run / "config.json").read_text()))
    env, raw = make_env(cfg, a.seed)
    if raw.driver.mode == "train":
        raise SystemExit(f"{a.run} trained with train_mode='train': its episodes have no place, so no success")
    rng, outcomes = np.random.default_rng(a.seed), []
    td = env.reset()
    while len(outcomes) < a.episodes:
        td["action"] = torch.as_tensor(np.tanh(rng.normal(0.0, a.sigma, 6)), dtype=torch.float32)
        td = env.step(td)
        done = bool(td["next", "done"])
        td = step_mdp(td)
        if done:
            outcomes.append(raw.driver.last_info["reason"])
            td = env.reset()
    env.close()
    print(json.dumps({"run": str(a.run), "sigma": a.sigma, "episodes": a.episodes,
                      "success": outcomes.count("success"), "reasons": dict(Counter(outcomes))}))


if __name__ == "__main__":
    main()
