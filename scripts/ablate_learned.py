"""Ablation of a learned-grasp-parameters recipe: the recipe with one ingredient removed in turn.  Resumable.

``--recipe`` names the recipe (docs/results/learned-grasp-parameters.md): the best one of the shipped scene,
``episode-rlpd-centred-eq9`` (the default), the synergy-centred ``episode-rlpd``, or the two-attempt recipe
with 3 rad/s finger servos, ``episode-rlpd-centred-eq9-retry-js3`` (docs/results/servo-speed.md), or that recipe with finger friction 1.2,
``episode-rlpd-centred-eq9-retry-js3-fric1.2`` (docs/results/finger-friction.md), whose
differences are taken against the synergy of their own scene.  Each row trains the
recipe with a few ``--set`` changes, one seed, the paper's budget of 400 training episodes, then evaluates the
policy on the protocol's episodes (``--repeats`` repetitions of every test object; the same episodes as the
synergy's) and tabulates success and the paired differences against the synergy and against the full recipe
on those episodes.  The full recipe's row is the committed evaluation of the recipe's seed 0, restricted to
the same repetitions; a row whose settings are those of a committed run (another recipe of the page) reads
that run instead of training it again (``tests/test_ablation.py`` checks that the settings build the
committed run's config):

1. train the rows ``--train-jobs`` at a time (finished runs are skipped, interrupted ones resumed):
   ``multifinger train --config configs/RECIPE.yaml --seed S --set ... --out RUNS/<row>``;
2. after each batch, evaluate its runs' final policies
   (``multifinger evaluate --policy sac --checkpoint RUNS/<row>/final.pt --repeats R --out RUNS/<row>/eval``;
   a folder with fewer repetitions is extended);
3. print a Markdown table and write ``RUNS/ablation.json``.

    python scripts/ablate_learned.py                                   # every row of the best recipe
    python scripts/ablate_learned.py --rows no-prior-data paper-observation
    python scripts/ablate_learned.py --recipe episode-rlpd --runs runs/ablation   # the synergy-centred recipe
    python scripts/ablate_learned.py --recipe episode-rlpd-centred-eq9-retry-js3 --repeats 2 --train-jobs 2
    python scripts/ablate_learned.py --stage table                     # tabulate what exists
    python scripts/ablate_learned.py --recipe episode-rlpd --stage table --runs results/learned-grasp-parameters/ablation

A row's records are ``RUNS/<row>/eval`` (this script's layout) or ``RUNS/<row>/eval_seedS`` beside
``train_seedS`` (the committed records' layout).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.recipes import run_jobs  # noqa: E402
from multifinger import stats  # noqa: E402
from multifinger.atomic import atomic_write_json  # noqa: E402


@dataclass(frozen=True)
class Row:
    """One ingredient removed: what, the ``--set`` changes to the recipe, and (optional) the committed run
    (a folder of ``results/`` holding ``train_seed0/`` and ``eval_seed0/``) trained with exactly these settings."""

    removed: str
    settings: tuple[str, ...]
    committed: str | None = None


# per-step actions: the residual map on the synergy's schedule (50 steps an episode, 2x10^4 steps = 400
# episodes); prior data are one-decision episodes and cannot serve a per-step learner
PER_STEP = ("task.action_mode=residual", "prior_data=null", "total_steps=20000", "gradient_steps=1",
            "checkpoint_every=2000")
COMMON: dict[str, Row] = {
    "no-prior-data": Row("prior data (online data only, same budget)", ("prior_data=null",)),
    "paper-observation": Row("the full observation (Eq. 7 only: no wrist height, grasp z or phase)",
                             ("task.observation=paper",)),
    "twin-critics": Row("the critic ensemble (SAC's twin Q instead of 10 with REDQ's target)", ("num_critics=2",)),
}
EQ9 = ("task.reward.w1=5.0", "task.reward.w3=20.0", "task.success_bonus=0.0")
SUCCESS = ("task.reward.w1=0.0", "task.reward.w3=0.0", "task.success_bonus=1.0")
UNCENTRED = ("task.episode_action.centre_close_time_s=null", "task.episode_action.centre_commands_rad=null")
# rows of the two-attempt recipes (3 rad/s, with and without finger friction 1.2) besides the common ones
TWO_ATTEMPT: dict[str, Row] = {
    "success-reward": Row("Eq. 9's reward (the success of the place instead)", SUCCESS),
    "synergy-centred": Row("the centring on the train objects' best fixed grasp (a = 0 is the synergy)", UNCENTRED),
}


@dataclass(frozen=True)
class Recipe:
    """A recipe's ablation: the committed folder of its seed 0 (under ``results/``), its rows, and the synergy's
    protocol evaluation in the recipe's scene (under ``results/``; its episodes are the rows' episodes)."""

    reference: str
    rows: dict[str, Row]
    synergy: str = "paper-reproduction/eval_baseline"


RECIPES: dict[str, Recipe] = {
    "episode-rlpd-centred-eq9": Recipe("learned-grasp-parameters/centred-eq9", {
        **COMMON,
        "success-reward": Row("Eq. 9's reward (the success of the place instead: episode-rlpd-centred)", SUCCESS,
                              "learned-grasp-parameters/centred"),
        "synergy-centred": Row("the centring on the train objects' best fixed grasp (a = 0 is the synergy)",
                               UNCENTRED, "learned-grasp-parameters/ablation/eq9-reward"),
        "per-step-residual": Row("the per-episode action (per-step residual actions, AR(1) exploration noise, "
                                 "no prior data; Eq. 9 paid every step)",
                                 PER_STEP + UNCENTRED + ("noise_correlation=0.9",)),
        "per-step-residual-white-noise": Row("the per-episode action and correlated exploration (per-step "
                                             "residual, independent noise each step)", PER_STEP + UNCENTRED),
    }),
    "episode-rlpd": Recipe("learned-grasp-parameters", {
        **COMMON,
        "eq9-reward": Row("the protocol-aligned reward (Eq. 9 as written, no success term)", EQ9),
        "per-step-residual": Row("the per-episode action (per-step residual actions, AR(1) exploration noise, "
                                 "no prior data)", PER_STEP + ("noise_correlation=0.9",)),
        "per-step-residual-white-noise": Row("the per-episode action and correlated exploration (per-step "
                                             "residual, independent noise each step)", PER_STEP),
    }),
    # the two-attempt recipe with 3 rad/s servos; its synergy is the one of that scene.  The per-step rows are
    # the Eq. 9 recipe's (above): a per-step learner has no second decision to remove
    "episode-rlpd-centred-eq9-retry-js3": Recipe("learned-grasp-parameters/centred-eq9-retry-js3", {
        **COMMON,
        **TWO_ATTEMPT,
        "one-attempt": Row("the second attempt (one decision per episode, prior data without re-grasps: "
                           "episode-rlpd-centred-eq9-js3)",
                           ("task.episode_action.attempts=1", "prior_data=results/grasp-ceiling/train-js3"),
                           "learned-grasp-parameters/centred-eq9-js3"),
        "shipped-servos": Row("the 3 rad/s finger servos (the shipped 1 rad/s and its prior data: "
                              "episode-rlpd-centred-eq9-retry; its episodes are of the other scene)",
                              ("task.scene.gripper.joint_speed_radps=1.0", "prior_data=results/grasp-ceiling/train-retry"),
                              "learned-grasp-parameters/centred-eq9-retry"),
    }, synergy="grasp-ceiling/test-js3/variants/synergy"),
    # the same recipe with finger friction 1.2 (docs/results/finger-friction.md); its synergy is that scene's
    "episode-rlpd-centred-eq9-retry-js3-fric1.2": Recipe("learned-grasp-parameters/centred-eq9-retry-js3-fric1.2", {
        **COMMON,
        "no-prior-data": Row(COMMON["no-prior-data"].removed + " (seed 0 of episode-online-centred-eq9-retry-js3-fric1.2)",
                             COMMON["no-prior-data"].settings, "learned-grasp-parameters/online-centred-eq9-retry-js3-fric1.2"),
        **TWO_ATTEMPT,
        "one-attempt": Row("the second attempt (one decision per episode, prior data without re-grasps)",
                           ("task.episode_action.attempts=1", "prior_data=results/grasp-ceiling/train-js3-fric1.2")),
        "paper-friction": Row("the finger friction 1.2 (the paper's 0.8 and its prior data: "
                              "episode-rlpd-centred-eq9-retry-js3; its episodes are of the other scene)",
                              ("task.scene.gripper.lateral_friction=0.8",
                               "prior_data=results/grasp-ceiling/train-retry-js3"),
                              "learned-grasp-parameters/centred-eq9-retry-js3"),
    }, synergy="grasp-ceiling/test-js3-fric1.2/variants/synergy"),
}


def multifinger(*argv: str) -> list[str]:
    """A ``multifinger`` command line run with this interpreter."""
    return [sys.executable, "-m", "agents.cli", *argv]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--recipe", choices=list(RECIPES), default="episode-rlpd-centred-eq9", help="the recipe ablated")
    p.add_argument("--rows", nargs="+", default=None, help="rows to run (default: all of the recipe's)")
    p.add_argument("--stage", choices=["all", "table"], default="all", help="table: only tabulate what exists")
    p.add_argument("--seed", type=int, default=0, help="training seed of every row")
    p.add_argument("--runs", type=Path, default=None, help="run folders (default: runs/ablation/RECIPE)")
    p.add_argument("--synergy", type=Path, default=None,
                   help="the synergy's protocol evaluation (default: the recipe's, in its scene)")
    p.add_argument("--policy-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword of the evaluated sac policy, e.g. candidates=64 (repeatable)")
    p.add_argument("--repeats", type=int, default=5, help="repetitions of every test object (the protocol's: 5)")
    p.add_argument("--train-jobs", type=int, default=1, help="training processes at a time")
    args = p.parse_args(argv)
    reference, table_rows = RECIPES[args.recipe].reference, RECIPES[args.recipe].rows
    synergy_folder = args.synergy or ROOT / "results" / RECIPES[args.recipe].synergy
    rows = args.rows if args.rows is not None else list(table_rows)
    unknown = [r for r in rows if r not in table_rows]
    if unknown:
        p.error(f"--rows: {unknown} are not rows of {args.recipe}; expected some of {list(table_rows)}")
    if not 1 <= args.repeats <= 5:
        p.error(f"--repeats must be 1..5 (the protocol's repetitions), got {args.repeats}")
    if args.train_jobs < 1:
        p.error(f"--train-jobs must be >= 1, got {args.train_jobs}")
    runs = (args.runs or Path("runs") / "ablation" / args.recipe).resolve()
    recipe = f"configs/{args.recipe}.yaml"
    trained = [r for r in rows if table_rows[r].committed is None]
    if args.stage == "all":
        for k in range(0, len(trained), args.train_jobs):  # a batch of rows trains in parallel, then is evaluated
            batch = trained[k:k + args.train_jobs]
            jobs = []
            for row in batch:
                out = runs / row
                if (out / "final.pt").exists():
                    continue
                sets = [a for s in table_rows[row].settings for a in ("--set", s)]
                resume = ["--resume"] if (out / "checkpoint.pt").exists() else []
                jobs.append((row, multifinger("train", "--config", recipe, "--seed", str(args.seed), *sets, "--out",
                                              str(out), "--no-progress", *resume), runs / f"{row}.train.log"))
            run_jobs(jobs, args.train_jobs, ROOT)
            for row in batch:
                extra = [a for s in args.policy_arg for a in ("--policy-arg", s)]
                with open(runs / f"{row}.eval.log", "a") as log:
                    subprocess.run(multifinger("evaluate", "--policy", "sac", "--checkpoint",
                                               str(runs / row / "final.pt"), *extra, "--repeats", str(args.repeats),
                                               "--out", str(runs / row / "eval")),
                                   cwd=ROOT, check=True, stdout=log, stderr=subprocess.STDOUT)

    def records(folder: Path) -> list[dict]:
        path = folder / "episodes.jsonl"
        return [r for r in stats.read_records(path) if r["repeat"] < args.repeats] if path.exists() else []

    def folders(row: str) -> tuple[Path, Path]:  # (evaluation, training run) of a row
        committed = reference if row == "full-recipe" else table_rows[row].committed
        if committed is not None:
            folder = ROOT / "results" / committed
        elif (runs / row / "eval").exists() or not (runs / row / f"eval_seed{args.seed}").exists():
            return runs / row / "eval", runs / row  # this script's own layout
        else:  # the layout of the committed records (results/learned-grasp-parameters/ablation/<row>/)
            folder = runs / row
        return folder / f"eval_seed{args.seed}", folder / f"train_seed{args.seed}"

    synergy = records(synergy_folder)
    base = stats.success_table(synergy)
    out_rows, lines = [], ["| removed | success | 95 % CI | − synergy, points (paired 95 % CI) | − the recipe, paired "
                           "| training wall s |", "|---|---|---|---|---|---|"]
    lines.append(stats.md_row(["(the synergy)", stats.fmt_pct(stats.mean_success(synergy)),
                               stats.fmt_ci(stats.table_ci(base)), "", "", ""]))
    recipe_records = records(folders("full-recipe")[0])
    removed = {"full-recipe": "nothing (the recipe, seed 0)", **{row: table_rows[row].removed for row in rows}}
    for row in removed:
        eval_folder, train_folder = folders(row)
        recs = recipe_records if row == "full-recipe" else records(eval_folder)
        if not recs:
            continue
        table, keys = stats.success_table(recs), {(r["object_id"], r["repeat"]) for r in recs}
        same = stats.success_table([r for r in synergy if (r["object_id"], r["repeat"]) in keys])  # the same episodes
        d = stats.paired_diff(table, same)
        full = [r for r in recipe_records if (r["object_id"], r["repeat"]) in keys]
        d_recipe = None if row == "full-recipe" or not full else stats.paired_diff(table, stats.success_table(full))
        summary = train_folder / "summary.json"
        wall = json.loads(summary.read_text())["wall_s"] if summary.exists() else None
        settings = list(table_rows[row].settings) if row in table_rows else []
        out_rows.append({"row": row, "removed": removed[row], "settings": settings, "episodes": len(recs),
                         "success": stats.mean_success(recs), "ci95": stats.table_ci(table), "diff_vs_synergy": d,
                         "diff_vs_recipe": d_recipe, "train_wall_s": wall, "records": str(eval_folder.relative_to(ROOT)
                                                              if eval_folder.is_relative_to(ROOT) else eval_folder)})
        lines.append(stats.md_row([removed[row], stats.fmt_pct(out_rows[-1]["success"]),
                                   stats.fmt_ci(out_rows[-1]["ci95"]), stats.fmt_diff(d),
                                   "" if d_recipe is None else stats.fmt_diff(d_recipe), "" if wall is None else f"{wall:,.0f}"]))
    print("\n".join(lines))
    atomic_write_json(runs / "ablation.json", {"recipe": recipe, "seed": args.seed, "repeats": args.repeats,
                                              "policy_args": args.policy_arg, "rows": out_rows}, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
