"""The ``multifinger`` command: bad input ends in one line on stderr and exit status 2, ``--help`` works
on every sub-command and shows the defaults, and the console script is :func:`agents.cli.main`.

The command runs in-process through :func:`agents.cli.main`; none of these cases runs an episode.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from agents import cli
from agents.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of ``multifinger *argv``."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own exits (usage errors, --help)
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(("multifinger: error:", "multifinger train:")) or "error:" in lines[0], lines[0]
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


# ------------------------------------------------------------------ values refused by the parser
@pytest.mark.parametrize("argv, fragments", [
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--limit", "-3"], ["--limit", "'-3'", "positive integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--limit", "0"], ["--limit", "'0'", "positive integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--repeats", "-1"], ["--repeats", "'-1'", "positive integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--repeats", "0"], ["--repeats", "'0'", "positive integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--workers", "0"], ["--workers", "'0'", "positive integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--seed", "-1"], ["--seed", "'-1'", "non-negative integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--limit", "two"], ["--limit", "'two'", "integer"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--set", "max_steps"], ["--set", "'max_steps'", "KEY=VALUE"]),
    (["evaluate", "--policy", "baseline", "--out", "OUT", "--policy-arg", "=1"], ["--policy-arg", "'=1'", "KEY=VALUE"]),
    (["evaluate", "--policy", "sac", "--out", "OUT", "--checkpoint", "/nonexistent.pt"],
     ["--checkpoint", "/nonexistent.pt", "existing file"]),
    (["lift-test", "--objects", "-2"], ["--objects", "'-2'", "positive integer"]),
    (["lift-test", "--objects", "0"], ["--objects", "'0'", "positive integer"]),
    (["train", "--algo", "sac", "--out", "OUT", "--steps", "-5"], ["--steps", "'-5'", "positive integer"]),
    (["train", "--algo", "sac", "--out", "OUT", "--seed", "-1"], ["--seed", "'-1'", "non-negative integer"]),
    (["train", "--algo", "sac", "--out", "OUT", "--set", "seed"], ["--set", "'seed'", "KEY=VALUE"]),
    (["train", "--algo", "nope", "--out", "OUT"], ["--algo", "'nope'", "sac"]),
    (["train", "--config", "/nonexistent.yaml", "--out", "OUT"], ["--config", "/nonexistent.yaml", "paper-sac"]),
    (["quickstart", "--out", "OUT", "--limit", "0"], ["--limit", "'0'", "positive integer"]),
    (["bench", "episode", "--episodes", "0"], ["--episodes", "'0'", "positive integer"]),
    (["ceiling", "--out", "OUT", "--variants", "nope"], ["unknown variant(s) ['nope']", "F0.4_2s"]),
    (["ceiling", "--out", "OUT", "--set", "action_mode=residual"], ["--set action_mode", "variants set action_mode"]),
    (["ceiling", "--out", "OUT", "--set", "scene.gripper.joint_speed_radps=0"], ["joint_speed_radps", "positive"]),
    (["lift-test", "--set", "reward.w1=1"], ["--set reward.w1", "scene.* settings only"]),
    (["lift-test", "--set", "scene.gripper.nope=1"], ["'nope'", "GripperConfig"]),
    (["bench", "scene", "--episodes", "3"], ["--episodes 3", "only 'bench episode'"]),
    (["vision", "show", "--out", "OUT", "--object", "99999"], ["--object", "99999", "no split"]),
    (["vision", "train", "--out", "OUT", "--epochs", "0"], ["--epochs", "'0'", "positive integer"]),
    (["vision", "evaluate", "--n-objects", "-4"], ["--n-objects", "'-4'", "positive integer"]),
])
def test_bad_values_are_one_line_and_exit_2(argv, fragments, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run([out if a == "OUT" else a for a in argv], capsys)
    assert_one_line_error(code, err, *fragments)
    assert not out.exists()  # refused before anything was written


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("not a folder")
    for argv in (["evaluate", "--policy", "baseline"], ["quickstart"], ["train", "--algo", "sac"]):
        code, _, err = run(argv + ["--out", f], capsys)
        assert_one_line_error(code, err, "--out", str(f), "folder")
    assert f.read_text() == "not a folder"


# ------------------------------------------------------------------ values refused by the command, before any episode
@pytest.mark.parametrize("extra, fragments", [
    (["--policy", "nope"], ["'nope'", "baseline", "sac"]),
    (["--policy", "sac"], ["sac", "checkpoint"]),
    (["--policy", "masac"], ["masac", "checkpoint"]),
    (["--policy", "baseline", "--policy-arg", "nope=1"], ["'nope'", "close_command_rad"]),
    (["--policy", "baseline", "--set", "nope.x=1"], ["'nope.x'", "max_steps"]),
    (["--policy", "baseline", "--set", "max_steps=abc"], ["max_steps", "abc", "int"]),
    (["--policy", "baseline", "--set", "max_steps=2.5"], ["max_steps", "2.5", "int"]),
    (["--policy", "baseline", "--set", "residual.latch_pose=3"], ["residual.latch_pose", "bool"]),
    (["--policy", "baseline", "--set", "max_steps=0"], ["max_steps", "0"]),
    (["--policy", "baseline", "--set", "planner=geometric"], ["planner", "--planner"]),
])
def test_bad_policy_or_settings_are_one_line_and_exit_2(extra, fragments, tmp_path, capsys):
    out = tmp_path / "eval"
    code, _, err = run(["evaluate", "--limit", "1", "--repeats", "1", *extra, "--out", out], capsys)
    assert_one_line_error(code, err, *fragments)
    assert not out.exists()  # checked before the evaluator created its folder


def test_unknown_keyword_of_a_learned_policy_names_the_accepted_ones(tmp_path, capsys):
    ck = tmp_path / "final.pt"
    ck.write_bytes(b"")  # the keyword is refused before the checkpoint is read
    code, _, err = run(["evaluate", "--policy", "sac", "--checkpoint", ck, "--policy-arg", "nope=1",
                        "--out", tmp_path / "eval"], capsys)
    assert_one_line_error(code, err, "'nope'", "deterministic")


def test_unreadable_checkpoint_is_one_line(tmp_path, capsys):
    ck = tmp_path / "final.pt"
    ck.write_bytes(b"this is no checkpoint")
    code, _, err = run(["evaluate", "--policy", "sac", "--checkpoint", ck, "--out", tmp_path / "eval"], capsys)
    assert_one_line_error(code, err, str(ck))


def test_out_holding_another_evaluation_is_refused_before_any_episode(tmp_path, capsys):
    out = tmp_path / "eval"
    out.mkdir()
    meta = {"spec": {"policy": "random"}, "spec_key": "0" * 16}
    (out / "meta.json").write_text(json.dumps(meta))
    code, _, err = run(["evaluate", "--policy", "baseline", "--limit", "1", "--repeats", "1", "--out", out], capsys)
    assert_one_line_error(code, err, str(out), "different evaluation")
    assert json.loads((out / "meta.json").read_text()) == meta
    assert not (out / "episodes.jsonl").exists()


@pytest.mark.parametrize("extra, fragments", [
    (["--set", "task.max_steps=abc"], ["task.max_steps", "abc", "expected int"]),
    (["--set", "task.residual.nope=1"], ["'nope'", "ResidualConfig"]),
    (["--set", "task.residual.latch_pose=3"], ["task.residual.latch_pose", "expected bool"]),
    (["--set", "nope=1"], ["'nope'", "SACConfig", "total_steps"]),
    (["--set", "task.success_bonus=5"], ["success_bonus", "train_mode"]),
    (["--set", "share_fingers=false"], ["'share_fingers'", "SACConfig"]),
    (["--set", "seed=3", "--seed", "4"], ["--seed", "seed=3", "once"]),
    (["--config", "paper-masac"], ["'sac' by --algo", "'masac'", "paper-masac.yaml"]),
])
def test_train_with_a_bad_setting_is_one_line(extra, fragments, tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run(["train", "--algo", "sac", "--set", "task.planner=geometric", *extra, "--out", out], capsys)
    assert_one_line_error(code, err, *fragments)
    assert not out.exists()


def test_train_with_a_bad_config_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "recipe.yaml"
    f.write_text("algo: sac\ntask:\n  reward:\n    w2: [1, 2]\n")
    code, _, err = run(["train", "--config", f, "--out", tmp_path / "run"], capsys)
    assert_one_line_error(code, err, str(f), "task.reward.w2", "expected float")
    f.write_text("algo: sac\ntask: {max_steps: 50\n")  # not YAML
    code, _, err = run(["train", "--config", f, "--out", tmp_path / "run"], capsys)
    assert_one_line_error(code, err, str(f), "YAML")
    code, _, err = run(["train", "--set", "seed=1", "--out", tmp_path / "run"], capsys)
    assert_one_line_error(code, err, "no algorithm", "--algo")
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------ report and episode
def _results(tmp_path: Path) -> Path:
    """One hand-made evaluation folder (a baseline on one test object)."""
    ev = tmp_path / "results" / "eval_baseline"
    ev.mkdir(parents=True)
    spec = {"policy": "baseline", "split": "test", "repeats": 1, "limit": 1, "base_seed": 0, "planner": "ggcnn",
            "policy_kwargs": {}, "task_overrides": {}}
    (ev / "meta.json").write_text(json.dumps({"spec": spec}))
    (ev / "episodes.jsonl").write_text(json.dumps({"object_id": 0, "repeat": 0, "seed": 1, "success": True,
                                                   "reason": "success"}) + "\n")
    return tmp_path / "results"


@pytest.mark.parametrize("argv, fragments", [
    (["report", "MISSING", "--out", "OUT"], ["PATH", "MISSING", "existing folder"]),
    (["report", "RESULTS", "--out", "OUT", "--reference", "nope"], ["--reference", "'nope'", "baseline"]),
    (["report", "RESULTS", "--out", "OUT", "--media-for", "nope"], ["--media-for", "'nope'", "baseline"]),
    (["report", "RESULTS", "--out", "OUT", "--no-media", "--media-for", "baseline"], ["--media-for", "--no-media"]),
    (["report", "RESULTS", "--out", "OUT", "--window", "0"], ["--window", "'0'", "positive integer"]),
    (["report", "RESULTS", "--out", "OUT", "--table", "table.txt"], ["--table", "table.txt", ".json"]),
    (["report", "EMPTY", "--out", "OUT"], ["no evaluation", "EMPTY"]),
    (["report", "BADMETA", "--out", "OUT"], ["meta.json", "not valid JSON"]),
    (["episode", "--policy", "baseline", "--object", "0", "--out", "OUT.txt"], ["--out", "OUT.txt", ".png, .gif, .mp4"]),
    (["episode", "--policy", "baseline", "--object", "99999", "--out", "OUT.png"], ["--object", "99999", "no split"]),
    (["episode", "--policy", "baseline", "--object", "1", "--out", "OUT.png"], ["--object 1", "test split"]),
    (["episode", "--policy", "baseline", "--object", "0", "--seed", "1", "--repeat", "2", "--out", "OUT.png"],
     ["--repeat", "--seed"]),
    (["episode", "--policy", "baseline", "--object", "0", "--seed", "-1", "--out", "OUT.png"], ["--seed", "'-1'", "non-negative"]),
    (["episode", "--policy", "baseline", "--object", "0", "--fps", "0", "--out", "OUT.png"], ["--fps", "'0'", "positive integer"]),
    (["episode", "--policy", "baseline", "--object", "0", "--fps", "500", "--out", "OUT.png"], ["--fps", "'500'", "1 to 60"]),
    (["episode", "--policy", "baseline", "--object", "0", "--frames", "1", "--out", "OUT.png"], ["--frames", "'1'", "2 to 12"]),
    (["episode", "--policy", "baseline", "--object", "0"], ["--out", "--gui"]),
    (["episode", "--policy", "nope", "--object", "0", "--out", "OUT.png"], ["'nope'", "baseline", "sac"]),
    (["episode", "--policy", "sac", "--object", "0", "--out", "OUT.png"], ["sac", "checkpoint"]),
    (["episode", "--policy", "baseline", "--object", "0", "--set", "max_steps=abc", "--out", "OUT.png"],
     ["max_steps", "abc", "int"]),
    (["episode", "--policy", "baseline", "--object", "0", "--split", "nope", "--out", "OUT.png"], ["--split", "'nope'"]),
])
def test_report_and_episode_refuse_bad_values_in_one_line(argv, fragments, tmp_path, capsys):
    results = _results(tmp_path)
    (tmp_path / "empty").mkdir()
    bad = tmp_path / "bad" / "eval"
    bad.mkdir(parents=True)
    (bad / "meta.json").write_text("{not json")
    (bad / "episodes.jsonl").write_text("")
    names = {"RESULTS": results, "MISSING": tmp_path / "missing", "EMPTY": tmp_path / "empty", "BADMETA": tmp_path / "bad",
             "OUT": tmp_path / "out", "OUT.txt": tmp_path / "out.txt", "OUT.png": tmp_path / "out.png"}
    code, _, err = run([names.get(a, a) for a in argv], capsys)
    fragments = [str(names[f]) if f in names else f for f in fragments]
    assert_one_line_error(code, err, *fragments)
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.png").exists()  # refused before anything was written


# ------------------------------------------------------------------ errors that are not bad input, --debug
def test_debug_prints_the_traceback(tmp_path, capsys):
    code, _, err = run(["--debug", "evaluate", "--policy", "nope", "--out", tmp_path / "e"], capsys)
    assert code == 2
    assert "Traceback" in err and "unknown policy 'nope'" in err


def test_an_unexpected_exception_is_one_line_and_exit_1(monkeypatch, tmp_path, capsys):
    def broken(args):
        raise KeyError("internal")

    monkeypatch.setattr(cli, "_quickstart", broken)
    code, _, err = run(["quickstart", "--out", tmp_path / "q"], capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1
    assert "KeyError" in lines[0] and "--debug" in lines[0]
    code, _, err = run(["--debug", "quickstart", "--out", tmp_path / "q"], capsys)
    assert code == 1 and "Traceback" in err and "KeyError" in err


# ------------------------------------------------------------------ --help everywhere
def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, path + (name,))


def test_help_on_every_sub_command_names_every_option_and_its_default(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "2000")  # no wrapping: every option and default on its line
    commands = dict(_commands(build_parser()))
    assert {("evaluate",), ("train",), ("quickstart",), ("bench",), ("lift-test",), ("report",), ("episode",),
            ("vision", "train"), ("vision", "evaluate"), ("vision", "show")} <= set(commands)
    for path, parser in commands.items():
        code, out, err = run([*path, "--help"], capsys)
        assert code == 0 and err == "", (path, err)
        for action in parser._actions:
            for opt in action.option_strings:
                assert opt in out, (path, opt)
            if action.option_strings and action.default not in (None, argparse.SUPPRESS):
                assert f"(default: {action.default})" in out, (path, action.dest)


@pytest.mark.parametrize("path, expected", [
    (["evaluate"], ["(default: 5)", "(default: test)", "(default: ggcnn)"]),
    (["lift-test"], ["--objects", "(default: 20)"]),
    (["quickstart"], ["(default: 10)", "(default: runs/quickstart)"]),
    (["vision", "train"], ["--n-images", "(default: 1200)", "--epochs", "(default: 5)", "(default: ggcnn)"]),
    (["vision", "evaluate"], ["--n-objects", "--no-execute", "(default: 1000)", "(default: fp32)"]),
])
def test_help_shows_the_documented_defaults(path, expected, monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "2000")
    code, out, _ = run([*path, "--help"], capsys)
    assert code == 0
    for text in expected:
        assert text in out, text


def test_vision_options_reach_the_standalone_modules():
    from multifinger.vision.options import add_evaluate_args, add_train_args, standalone_parser

    a = standalone_parser("train", "", add_train_args).parse_args(["--epochs", "2", "--arch", "ggcnn2"])
    assert (a.epochs, a.arch, a.n_images) == (2, "ggcnn2", 1200)
    a = build_parser().parse_args(["vision", "evaluate", "--n-objects", "3", "--no-execute"])
    assert (a.n_objects, a.no_execute, a.seed) == (3, True, 1000)
    assert standalone_parser("evaluate", "", add_evaluate_args).parse_args(["--n-objects", "3", "--no-execute"]) == \
        argparse.Namespace(**{k: v for k, v in vars(a).items() if k not in ("command", "vision_command", "func", "debug")})


# ------------------------------------------------------------------ the console script
def test_the_console_script_is_the_agents_entry_point():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["multifinger"] == "agents.cli:main"
