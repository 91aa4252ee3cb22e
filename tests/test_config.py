"""One run config: the algorithm's dataclass with the episodes' TaskConfig as ``task``, built from the recipes in
``configs/`` and dotted ``--set`` settings (OmegaConf over the dataclasses), written whole to ``config.json``.

No episode runs here: the configs are built and compared with the committed run records.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from agents.common import TrainConfig, config_from_args, config_from_dict, task_overrides_from_config, upgrade_config
from agents.masac import MASACConfig
from agents.sac import SACConfig
from agents.train_cli import build_parser, build_run_config
from multifinger.config import GripperConfig
from multifinger.task import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
RECIPES = sorted((ROOT / "configs").glob("*.yaml"))


def _leaves(d: dict, prefix: str = "") -> dict:
    """A nested dict as dotted key → value."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# ------------------------------------------------------------------ the recipes
def test_there_is_a_recipe_for_the_paper_and_every_reported_variant():
    names = {p.stem for p in RECIPES}
    assert {"paper-sac", "paper-masac", "paper-masac-unshared", "paper-isac", "paper-isac-unshared"} <= names
    # every trained SAC variant of docs/results/sac-variants.md has its folder of records; a -60k row is its
    # 2x10^4-step recipe continued with --steps 60000
    variants = {p.parent.parent.name.removesuffix("-60k")
                for p in (ROOT / "results" / "sac-variants").glob("*/train/config.json")}
    assert len(variants) == 17 and variants <= names, sorted(variants - names)


@pytest.mark.parametrize("recipe", RECIPES, ids=[p.stem for p in RECIPES])
def test_every_recipe_builds_its_config(recipe, tmp_path):
    import yaml

    cfg = build_run_config(["--config", str(recipe), "--out", str(tmp_path / "run")])
    assert isinstance(cfg, TrainConfig) and isinstance(cfg.task, TaskConfig)
    assert cfg.algo == yaml.safe_load(recipe.read_text())["algo"]
    assert type(cfg) is (SACConfig if cfg.algo == "sac" else MASACConfig)
    assert not (tmp_path / "run").exists()  # building a config writes nothing


# recipe → the committed runs it reproduces (the settings the scripts train them with: --seed S --steps N --no-progress)
REPRODUCED = [("paper-sac", f"paper-reproduction/train_paper_seed{s}", s, 20_000) for s in (0, 1, 2)]
REPRODUCED += [(f"paper-{algo}{'' if share == 'shared' else '-unshared'}",
                f"multiagent-ablation/train_{algo}_{share}_seed{s}", s, 20_000)
               for algo in ("masac", "isac") for share in ("shared", "unshared") for s in (0, 1, 2)]
REPRODUCED += [(p.parent.parent.name.removesuffix("-60k"), str(p.parent.relative_to(ROOT / "results")), 0,
                60_000 if p.parent.parent.name.endswith("-60k") else 20_000)
               for p in sorted((ROOT / "results" / "sac-variants").glob("*/train/config.json"))]


@pytest.mark.parametrize("recipe, run, seed, steps", REPRODUCED, ids=[r[1] for r in REPRODUCED])
def test_a_recipe_builds_the_config_of_the_committed_run_it_reproduces(recipe, run, seed, steps, tmp_path):
    saved = json.loads((ROOT / "results" / run / "config.json").read_text())  # the earlier, flat layout
    fused = ["--set", "loss=fused"] if run.startswith("multiagent-ablation/") else []  # the ablation ran with it
    cfg = build_run_config(["--config", recipe, *fused, "--seed", str(seed), "--steps", str(steps), "--no-progress",
                            "--out", str(tmp_path)])
    built = _leaves(cfg.to_dict())
    recorded = _leaves(config_from_dict(type(cfg), saved).to_dict())
    # the settings the record states: its own keys in this layout (its null w2 stated RewardConfig's w2)
    stated = set(_leaves(upgrade_config(saved, type(cfg)))) | ({"task.reward.w2"} if "reward_w2_per_m" in saved else set())
    assert len(stated) >= 25
    assert {k: built[k] for k in stated} == {k: recorded[k] for k in stated}
    # and every setting in which the recipe departs from the defaults is one the record states
    default = _leaves(dataclasses.replace(type(cfg)(algo=cfg.algo), seed=seed, total_steps=steps, progress=False)
                      .to_dict())
    changed = {k for k in built if built[k] != default[k]}
    assert changed - stated <= UNRECORDED.get(recipe, set()), changed - stated


# recipe settings that their runs' records predate: docs/results/sac-variants.md gives them in its recipe column
UNRECORDED = {"residual-nolatch": {"task.residual.latch_pose"}, "residual-nolatch-kt": {"task.residual.latch_pose"}}


def test_the_old_flat_layout_is_read_with_its_settings_where_they_live_now():
    saved = json.loads((ROOT / "results/sac-variants/place-mode-bonus200-residual-fingers-warmup/train/config.json")
                       .read_text())
    cfg = config_from_dict(SACConfig, saved)
    assert (saved["episode_steps"], saved["action_mode"], saved["success_bonus"]) == (50, "residual", 200.0)
    assert (cfg.task.max_steps, cfg.task.action_mode, cfg.task.observe_phase, cfg.task.success_bonus) == \
           (50, "residual", True, 200.0)
    assert (cfg.task.residual.h_range_m, cfg.task.residual.phi_range_rad) == (0.0, 0.0)  # its task_overrides
    assert (cfg.kt_scale, cfg.actor_warmup_steps, cfg.train_mode) == (0.01, 5000, "place")
    assert task_overrides_from_config(saved) == task_overrides_from_config(cfg.to_dict()) == {
        "action_mode": "residual", "observe_phase": True, "residual.h_range_m": 0.0, "residual.phi_range_rad": 0.0}
    w2 = json.loads((ROOT / "results/sac-variants/kt-cm-w2-dm/train/config.json").read_text())
    assert config_from_dict(SACConfig, w2).task.reward.w2 == 10.0  # reward_w2_per_m
    # an ISAC run's config.json as an earlier layout wrote it (a run of the multi-agent ablation before it was redone)
    masac = json.loads((ROOT / "tests/data/isac-config-flat-layout.json").read_text())
    assert masac["phi_half_range_rad"] is None  # recorded as null by an earlier layout: not a MASAC setting
    m = config_from_dict(MASACConfig, masac)
    assert (m.algo, m.share_fingers, m.seed) == ("isac", False, 1)


# ------------------------------------------------------------------ one place per setting
def test_no_setting_exists_twice():
    task = {f.name for f in dataclasses.fields(TaskConfig)}
    for cls in (SACConfig, MASACConfig):
        names = {f.name for f in dataclasses.fields(cls)}
        assert not names & task, names & task
        assert not names & {"episode_steps", "planner", "reward_w2_per_m", "task_overrides", "action_mode"}


def test_the_run_folder_config_round_trips(tmp_path):
    cfg = build_run_config(["--algo", "isac", "--set", "share_fingers=false", "--set", "task.reward.w2=100",
                            "--set", "task.scene.gripper.command_max_rad=0.3", "--set", "hidden=[32, 32, 32]",
                            "--seed", "4", "--out", str(tmp_path)])
    text = json.dumps(cfg.to_dict())
    back = config_from_dict(MASACConfig, json.loads(text))
    assert back == cfg and back.hidden == (32, 32, 32) and back.task.scene.pick_centre_m == (0.45, -0.15)
    assert json.loads(text)["task"]["reward"]["w2"] == 100.0 and json.loads(text)["algo"] == "isac"


# ------------------------------------------------------------------ the route: file, then --set, then shorthands
def _args(*argv: str, out: Path):
    return build_parser().parse_args([*argv, "--out", str(out)])


def test_settings_apply_in_order_defaults_file_set_shorthands(tmp_path):
    f = tmp_path / "recipe.yaml"
    f.write_text("algo: sac\nseed: 1\nlr: 1.0e-3\ntask:\n  max_steps: 25\n  reward: {w2: 10}\n")
    cfg = build_run_config(["--config", str(f), "--set", "lr=2e-3", "--set", "task.reward.w3=5", "--seed", "7",
                            "--steps", "500", "--no-progress", "--out", str(tmp_path / "run")])
    assert (cfg.seed, cfg.lr, cfg.total_steps, cfg.progress) == (7, 2e-3, 500, False)
    assert (cfg.task.max_steps, cfg.task.reward.w2, cfg.task.reward.w3) == (25, 10.0, 5.0)
    assert isinstance(cfg.task.reward.w2, float)  # an int where a float is declared is converted
    assert cfg.batch_size == SACConfig().batch_size  # untouched: the dataclass default
    with pytest.raises(ValueError, match="--seed and --set seed=2 both set seed"):
        build_run_config(["--algo", "sac", "--set", "seed=2", "--seed", "3", "--out", str(tmp_path)])


def test_any_field_of_an_algorithm_config_is_a_setting_without_being_listed_anywhere(tmp_path):
    @dataclasses.dataclass
    class WithUTD(SACConfig):
        utd_ratio: int = 1

    cfg = config_from_args(WithUTD, _args("--set", "utd_ratio=4", "--set", "task.action_mode=episode", out=tmp_path),
                           "sac")
    assert (cfg.utd_ratio, cfg.task.action_mode) == (4, "episode")
    with pytest.raises(ValueError, match=r"--set: setting utd_ratio='four': expected int"):
        config_from_args(WithUTD, _args("--set", "utd_ratio=four", out=tmp_path), "sac")
    with pytest.raises(ValueError, match=r"unknown setting 'utd_ratio' for SACConfig"):
        build_run_config(["--algo", "sac", "--set", "utd_ratio=4", "--out", str(tmp_path)])


@pytest.mark.parametrize("sets, message", [
    (["task.max_steps=2.5"], r"setting task.max_steps=2.5: expected int"),
    (["task.residual.latch_pose=3"], r"setting task.residual.latch_pose=3: expected bool"),
    (["layer_norm=yes"], r"setting layer_norm='yes': expected bool"),
    (["target_entropy=low"], r"setting target_entropy='low': expected float or null"),
    (["task.scene.pick_centre_m=[0.4]"], r"expected a list of 2 float"),
    (["hidden=[64, x]"], r"expected a list of int"),
    (["task=3"], r"expected a mapping of TaskConfig settings"),
    (["task.max_steps.x=1"], r"'x' is below a setting of type int"),
    (["task.scene.nope=1"], r"unknown setting 'nope' for SceneConfig \(key 'task.scene.nope'\); known: physics, arm"),
    (["task.max_steps=30"], r"checkpoint_every \(1000\) must be a positive multiple of task.max_steps \(30\)"),
])
def test_a_bad_setting_names_its_key_and_the_expected_type(sets, message, tmp_path):
    argv = ["--algo", "sac"] + [x for s in sets for x in ("--set", s)] + ["--out", str(tmp_path)]
    with pytest.raises(ValueError, match=message):
        build_run_config(argv)


def test_a_bad_recipe_file_names_itself(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("algo: sac\ntask:\n  reward:\n    w9: 1\n")
    with pytest.raises(ValueError, match=rf"{f}: unknown setting 'w9' for RewardConfig"):
        build_run_config(["--config", str(f), "--out", str(tmp_path)])
    f.write_text("- algo: sac\n")
    with pytest.raises(ValueError, match="expected a mapping of settings"):
        build_run_config(["--algo", "sac", "--config", str(f), "--out", str(tmp_path)])


def test_the_algorithm_comes_from_one_place(tmp_path):
    assert build_run_config(["--config", "paper-isac-unshared", "--out", str(tmp_path)]).algo == "isac"
    with pytest.raises(ValueError, match=r"'sac' by --algo, 'masac' by .*paper-masac.yaml: name one"):
        build_run_config(["--algo", "sac", "--config", "paper-masac", "--out", str(tmp_path)])
    with pytest.raises(ValueError, match="no algorithm given"):
        build_run_config(["--set", "seed=1", "--out", str(tmp_path)])
    with pytest.raises(ValueError, match=r"MASACConfig.algo must be one of \['masac', 'isac'\], got 'sac'"):
        MASACConfig(algo="sac")
    with pytest.raises(ValueError, match=r"SACConfig.algo must be one of \['sac'\]"):
        SACConfig(algo="isac")


def test_a_resume_starts_from_the_runs_own_config(tmp_path):
    first = build_run_config(["--config", "place-mode-bonus200-residual", "--seed", "3", "--out", str(tmp_path)])
    (tmp_path / "config.json").write_text(json.dumps(first.to_dict()))
    again = build_run_config(["--resume", "--out", str(tmp_path)])  # no --algo, no --config: the run's own
    assert again == first
    longer = build_run_config(["--resume", "--steps", "60000", "--out", str(tmp_path)])
    assert longer == dataclasses.replace(first, total_steps=60_000)
    assert build_run_config(["--config", "paper-sac", "--out", str(tmp_path)]) == SACConfig()  # no --resume: not read


def test_train_help_lists_at_most_ten_options(monkeypatch, capsys):
    from agents.cli import main

    monkeypatch.setenv("COLUMNS", "2000")
    with pytest.raises(SystemExit) as exc:
        main(["train", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    options = [line.split()[0].rstrip(",") for line in out.split("options:")[1].splitlines()
               if line.startswith("  -")]
    assert options == ["-h", "--algo", "--config", "--set", "--seed", "--steps", "--out", "--resume", "--no-progress"]
    assert len(options) <= 10


@pytest.mark.parametrize("settings, needle", [
    ({"spinning_friction_m": -0.001}, "spinning_friction_m must be a finite number >= 0, got -0.001"),
    ({"contact_stiffness_npm": 2000.0}, "set together or not at all, got (2000.0, None)"),
    ({"contact_stiffness_npm": 0.0, "contact_damping_nspm": 30.0}, "contact_stiffness_npm must be a positive"),
])
def test_bad_contact_settings_are_refused_naming_the_value(settings, needle) -> None:
    with pytest.raises(ValueError) as err:
        GripperConfig(**settings)
    assert needle in str(err.value)
