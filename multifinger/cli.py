"""Command-line building blocks of the simulation core and its physics-only sub-commands.

The ``multifinger`` command itself is assembled by :func:`agents.cli.main`, which adds the
sub-commands that run policies; this module holds what every sub-command shares:

* :class:`Parser`: an ``ArgumentParser`` whose usage errors are one line (``prog: error: …``,
  exit status 2) and whose ``--help`` shows every default;
* value checks for ``type=`` (:func:`positive_int`, :func:`object_id`, :func:`output_folder`, …),
  each refusing a bad value with a message naming it and what was expected;
* :func:`parse_key_values` and :func:`task_config_from_overrides` for ``--set KEY=VALUE`` settings;
* :func:`register`, which adds ``bench`` and ``lift-test``.

Heavy imports (PyBullet, torch) happen inside the sub-commands, so that ``--help`` starts fast.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

PLANNERS = ("ggcnn", "geometric")  # the values of multifinger.task.TaskConfig.planner


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: …)`` after every option's help, except where the default is ``None``
    (the help text then says what an unset option means)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None:
            return action.help or ""
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` with one-line usage errors (exit status 2) and defaults in ``--help``."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        """Print ``prog: error: message`` (one line, no usage block) and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def import_pybullet_quietly() -> None:
    """Import PyBullet with its build-time banner discarded (native code writes it to stderr on import),
    so that an error message is the only line a failed command writes there."""
    if "pybullet" in sys.modules:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)


# ------------------------------------------------------------------ values of type=
def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer (>= 1), got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, step counts that may be zero)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer (>= 0), got {text!r}")
    return value


def finite_float(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number (> 0), got {text!r}")
    return value


def object_id(text: str) -> int:
    """The id of an object in the train or test split (:func:`multifinger.objects.get_entry`)."""
    from multifinger.objects import get_entry

    value = _integer(text)
    try:
        get_entry(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def existing_file(text: str) -> str:
    """The path of an existing regular file."""
    if not Path(text).is_file():
        what = "a folder" if Path(text).is_dir() else "missing"
        raise argparse.ArgumentTypeError(f"{text!r} is {what}, expected an existing file")
    return text


def output_folder(text: str) -> str:
    """A folder that exists or can be created: anything but an existing non-folder."""
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, expected a folder (new or existing)")
    return text


def split_key_value(item: str) -> tuple[str, object]:
    """``"k=v"`` → ``(k, v)``; ``v`` is read as JSON when it parses (numbers, booleans, lists), else as text."""
    key, sep, raw = item.partition("=")
    if not sep or not key:
        raise ValueError(f"expected KEY=VALUE, got {item!r}")
    try:
        return key, json.loads(raw)
    except json.JSONDecodeError:
        return key, raw


def key_value(text: str) -> str:
    """A ``KEY=VALUE`` item (checked with :func:`split_key_value`, kept as text)."""
    try:
        split_key_value(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def parse_key_values(items: list[str] | None, flag: str) -> dict:
    """``["k=v", ...]`` → ``{k: v}`` (see :func:`split_key_value`); a malformed item exits naming ``flag``."""
    out = {}
    for item in items or []:
        try:
            key, value = split_key_value(item)
        except ValueError as exc:
            raise SystemExit(f"multifinger: {flag} {exc}") from None
        out[key] = value
    return out


# ------------------------------------------------------------------ episode settings
def task_config_from_overrides(overrides: dict, source: str = "--set", **base):
    """``TaskConfig(**base)`` with ``overrides`` (dotted keys) applied by :func:`multifinger.config.build_config`.

    Every key must name a setting, every value must be of that setting's type, and the result must pass the
    configs' own checks; otherwise a ValueError names the setting (and ``source``).  Used by the command line
    to refuse bad ``--set`` values before anything runs.
    """
    from multifinger.config import build_config
    from multifinger.task import TaskConfig

    return build_config(TaskConfig(**base), [(source, overrides)])


# ------------------------------------------------------------------ physics-only sub-commands
def _bench(args: argparse.Namespace) -> None:
    if args.episodes is not None and args.what != "episode":
        raise ValueError(f"--episodes {args.episodes}: only 'bench episode' takes it")
    if args.what == "scene":
        from multifinger.bench import main

        main()
    else:
        from multifinger.bench import main_episode

        main_episode(20 if args.episodes is None else args.episodes)


def _lift(args: argparse.Namespace) -> None:
    from multifinger.lift_test import main

    settings = parse_key_values(args.set, "--set")
    for key in settings:
        if not key.startswith("scene."):
            raise ValueError(f"--set {key}: the lift test runs the scene alone; it takes scene.* settings only")
    main(args.objects, task_config_from_overrides(settings).scene)


def register(sub) -> None:
    """Add ``bench`` and ``lift-test`` to the ``multifinger`` sub-command parser."""
    b = sub.add_parser("bench", help="speed benchmarks (print a table, then one JSON line)",
                       description="Speed benchmarks: print a table, then one JSON line.")
    b.add_argument("what", choices=["scene", "episode"],
                   help="scene: stepping the grasp scene; episode: whole protocol episodes of random actions, the "
                        "reset broken down by phase")
    b.add_argument("--episodes", type=positive_int, default=None,
                   help="episode: timed episodes (default: 20, after one untimed warm-up)")
    b.set_defaults(func=_bench)

    lt = sub.add_parser("lift-test", help="scripted lift: descend, close all fingers, lift 15 cm",
                        description="Scripted lift on test objects: descend, close all fingers, lift 15 cm, hold.")
    lt.add_argument("--objects", type=positive_int, default=20, help="number of test objects (the first N)")
    lt.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE",
                    help="scene setting (dotted, as in evaluate), e.g. scene.gripper.joint_speed_radps=3.0 "
                         "(repeatable)")
    lt.set_defaults(func=_lift)
