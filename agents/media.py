"""Pictures of one protocol episode: ``multifinger episode`` and the episodes shown by ``multifinger report``.

An episode is replayed with the evaluator's own code (:func:`agents.evaluation.episode_runner` and
:func:`agents.evaluation.run_episode`), so its record is the record an evaluation writes for the same
(spec, object, repetition, seed).  Frames come from the scene's side camera
(:meth:`multifinger.scene.GraspScene.render_side_view`), taken through the scene's per-physics-step
callback: rendering reads the scene and leaves the physics untouched.

Outputs, by the file's ending:

* ``.png`` — a keyframe strip: evenly spaced frames from the moment the arm starts moving to the end,
  each labelled with its time and the object's lift;
* ``.gif`` — every frame, played in simulated real time (imageio);
* ``.mp4`` — the same as an H.264 video (imageio with its ffmpeg plugin, ``imageio-ffmpeg``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from multifinger.cli import (PLANNERS, existing_file, key_value, non_negative_int, object_id, parse_key_values,
                             positive_int, task_config_from_overrides)

FORMATS = (".png", ".gif", ".mp4")
FRAME_SIZE_PX = (320, 240)  # width, height of the side camera's frames
# the side camera of the episode pictures: in front of the pick and target regions (y -0.15 and +0.2 m), at
# palm height, so the hand, the object and the red region fill the frame
CAMERA_EYE_M = (1.1, 0.02, 0.42)
CAMERA_LOOK_AT_M = (0.45, 0.03, 0.15)


@dataclass
class EpisodeFrames:
    """One replayed episode: its record and the side camera's frames (``start`` = first frame of the arm's motion)."""

    record: dict
    frames: list[np.ndarray] = field(default_factory=list)
    times_s: list[float] = field(default_factory=list)
    lifts_m: list[float] = field(default_factory=list)
    start: int = 0
    fps: float = 10.0


def replay(spec, object_id: int, seed: int, repeat: int = 0, fps: int = 10, capture: bool = True,
           gui: bool = False) -> EpisodeFrames:
    """Run one episode of the evaluation ``spec`` (an :class:`agents.evaluation.EvalSpec`) and keep its frames.

    ``fps`` frames per simulated second are rendered when ``capture``; ``gui`` shows the episode in PyBullet's
    window at simulated real time.  The returned record is what the evaluator records for this episode.
    """
    from agents.evaluation import episode_runner, run_episode

    if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise ValueError("--gui needs a display, and DISPLAY is not set (expected an X session)")
    task, policy = episode_runner(spec, gui=gui)
    scene = task.scene
    every = max(1, int(round(1.0 / (fps * scene.dt))))
    out = EpisodeFrames(record={}, fps=1.0 / (every * scene.dt))
    heights, targets = [], []

    def on_step(sc) -> None:
        if capture and sc.steps_since_reset % every == 0:
            out.frames.append(sc.render_side_view(*FRAME_SIZE_PX, eye_m=CAMERA_EYE_M, look_at_m=CAMERA_LOOK_AT_M))
            out.times_s.append(sc.steps_since_reset * sc.dt)
            heights.append(float(sc.object_state().position_m[2]) if sc.object_body is not None else float("nan"))
            targets.append(sc.wrist_target)
        if gui:
            time.sleep(sc.dt)

    scene.step_callback = on_step if (capture or gui) else None
    try:
        rec = run_episode(task, policy, object_id, repeat, seed)
    finally:
        scene.step_callback = None
        rest = scene.rest_height_m
        scene.close()
    rec.pop("duration_s", None)
    out.record = rec
    out.lifts_m = [h - rest for h in heights]
    # the frames before the arm's first move show the object dropping and settling
    out.start = next((i for i, t in enumerate(targets) if t != targets[0]), 0)
    out.start = max(0, out.start - int(round(0.5 * out.fps)))
    return out


def describe(record: dict) -> str:
    """``success`` or the failure reason, in words."""
    return "success" if record.get("success") else record.get("reason", "?").split(":")[0].replace("_", " ")


def keyframe_indices(ep: EpisodeFrames, n: int) -> list[int]:
    """``n`` evenly spaced frame indices from the start of the arm's motion to the last frame."""
    if not ep.frames:
        raise ValueError("the episode has no frames (run it with capture on)")
    idx = np.linspace(ep.start, len(ep.frames) - 1, n).round().astype(int)
    return sorted(set(int(i) for i in idx))


def write_strip(ep: EpisodeFrames, path: str | os.PathLike, title: str, n: int = 6, frame_width_in: float = 2.0,
                dpi: int = 100) -> Path:
    """A keyframe strip PNG: ``n`` frames side by side, each with its time and the object's lift."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from multifinger.atomic import atomic_write

    idx = keyframe_indices(ep, n)
    w, h = FRAME_SIZE_PX
    fig, axes = plt.subplots(1, len(idx), figsize=(frame_width_in * len(idx), frame_width_in * h / w + 0.55),
                             squeeze=False)
    for ax, i in zip(axes[0], idx):
        ax.imshow(ep.frames[i])
        lift = ep.lifts_m[i]
        ax.set_title(f"{ep.times_s[i]:.1f} s · lift {int(round(100 * lift))} cm" if np.isfinite(lift) else f"{ep.times_s[i]:.1f} s",
                     fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout(pad=0.3)
    try:
        return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi), binary=True)
    finally:
        plt.close(fig)


@contextlib.contextmanager
def _temp_beside(path: Path):
    """A temporary file name beside ``path`` with its ending (encoders choose the format by it), moved into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_animation(ep: EpisodeFrames, path: str | os.PathLike) -> Path:
    """The frames from the arm's first move as a GIF or an MP4 (by ``path``'s ending), at simulated real time."""
    path = Path(path)
    frames = ep.frames[ep.start:]
    if not frames:
        raise ValueError("the episode has no frames (run it with capture on)")
    if path.suffix == ".gif":
        import imageio.v3 as iio

        with _temp_beside(path) as tmp:
            iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / ep.fps, loop=0)
    elif path.suffix == ".mp4":
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg  # noqa: F401  (the encoder binary)
        except ImportError:
            raise ValueError(f"writing {path} needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                             f"or choose a .gif or .png file") from None
        with _temp_beside(path) as tmp:
            with imageio.get_writer(tmp, format="FFMPEG", fps=ep.fps, codec="libx264", quality=7,
                                    macro_block_size=16, ffmpeg_log_level="error") as writer:
                for f in frames:
                    writer.append_data(f)
    else:
        raise ValueError(f"{path}: expected a file ending in .gif or .mp4 for an animation")
    return path


def write_episode(ep: EpisodeFrames, path: str | os.PathLike, title: str, keyframes: int = 6) -> Path:
    """Write ``ep`` to ``path``: a keyframe strip (``.png``), a GIF or an MP4."""
    path = Path(path)
    if path.suffix == ".png":
        return write_strip(ep, path, title, keyframes)
    return write_animation(ep, path)


# ------------------------------------------------------------------ multifinger episode
def media_file(text: str) -> str:
    """An output file ending in .png (keyframe strip), .gif or .mp4; not an existing folder."""
    p = Path(text)
    if p.suffix.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(f"{text!r} has no known ending; expected a file ending in "
                                         f"{', '.join(FORMATS)}")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file ending in {', '.join(FORMATS)}")
    if p.parent.exists() and not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: {str(p.parent)!r} is a file, expected a folder")
    return str(p.with_suffix(p.suffix.lower()))


def keyframe_count(text: str) -> int:
    """The number of frames of a strip: an integer from 2 to 12."""
    value = positive_int(text)
    if not 2 <= value <= 12:
        raise argparse.ArgumentTypeError(f"expected an integer from 2 to 12 frames, got {text!r}")
    return value


def frame_rate(text: str) -> int:
    """Frames per simulated second: an integer from 1 to 60."""
    value = positive_int(text)
    if value > 60:
        raise argparse.ArgumentTypeError(f"expected an integer from 1 to 60 frames per second, got {text!r}")
    return value


def spec_from_options(policy: str, policy_args: list[str] | None, checkpoint: str | None, split: str,
                      planner: str, settings: list[str] | None):
    """The evaluation spec of ``multifinger evaluate`` with the same options (the checkpoint's episode settings,
    then ``--set``), every value checked; reads the checkpoint's settings but builds no policy."""
    from agents.evaluation import EvalSpec
    from agents.registry import check_policy_args
    from multifinger.config import config_diff

    kwargs, overrides = parse_key_values(policy_args, "--policy-arg"), parse_key_values(settings, "--set")
    if "planner" in overrides:
        raise ValueError(f"--set planner={overrides['planner']!r}: the planner of an episode is --planner")
    task_config_from_overrides(overrides, planner=planner)
    if checkpoint:
        kwargs["checkpoint"] = checkpoint
    check_policy_args(policy, kwargs)
    if checkpoint:
        from agents.learned import checkpoint_task_overrides

        overrides = {**checkpoint_task_overrides(checkpoint), **overrides}
    task = task_config_from_overrides(overrides, "the checkpoint's run config, then --set", planner=planner)
    overrides = config_diff(task, task_config_from_overrides({}, planner=planner))
    return EvalSpec(policy=policy, split=split, repeats=1, planner=planner, policy_kwargs=kwargs,
                    task_overrides=overrides)


def _episode(args: argparse.Namespace) -> None:
    from agents.evaluation import episode_seed
    from multifinger.objects import load_split

    if args.out is None and not args.gui:
        raise ValueError("--out is missing: name a .png, .gif or .mp4 file to write, or pass --gui to watch the episode")
    ids = [e.object_id for e in load_split(args.split)]
    if args.object not in ids:
        raise ValueError(f"--object {args.object} is not in the {args.split} split (expected one of its "
                         f"{len(ids)} objects, e.g. {ids[:5]}; --split chooses the split)")
    spec = spec_from_options(args.policy, args.policy_arg, args.checkpoint, args.split, args.planner, args.set)
    repeat = 0 if args.repeat is None else args.repeat
    seed = args.seed if args.seed is not None else episode_seed(spec.base_seed, repeat, args.object)
    ep = replay(spec, args.object, seed, repeat=repeat, fps=args.fps, capture=args.out is not None, gui=args.gui)
    rec = ep.record
    where = f"object {args.object}, {args.split} split, " + (f"seed {seed}" if args.seed is not None
                                                              else f"repetition {repeat} (seed {seed})")
    print(f"policy {args.policy}  {where}: {describe(rec)}  max lift {100 * rec['max_lift_m']:.1f} cm  "
          f"agent steps {rec['agent_steps']}  simulated {rec['sim_time_s']} s")
    if args.out is not None:
        write_episode(ep, args.out, f"{args.policy} · {where} · {describe(rec)}", args.frames)
        print(f"wrote {args.out} ({len(ep.frames) - ep.start} frames at {ep.fps:.0f} per simulated second)")


def register(sub) -> None:
    """Add ``episode`` to the ``multifinger`` parser."""
    from agents.evaluation import SPLITS
    from agents.registry import policy_names

    e = sub.add_parser("episode", help="replay one protocol episode as a keyframe strip, a GIF or an MP4",
                       description="Replays one episode of the paper's protocol (the evaluator's own code, so the "
                                   "same record as an evaluation's) and writes it from a camera beside the table: "
                                   "a keyframe strip (.png), a GIF or an MP4; --gui shows it in PyBullet's window.")
    e.add_argument("--policy", required=True, help=" | ".join(policy_names()))
    e.add_argument("--policy-arg", action="append", type=key_value, metavar="KEY=VALUE",
                   help="keyword argument of the policy, e.g. close_command_rad=0.4 for the baseline (repeatable)")
    e.add_argument("--checkpoint", type=existing_file, default=None,
                   help="checkpoint of a learned policy (needed by sac, masac, isac)")
    e.add_argument("--object", type=object_id, required=True, help="object id (in --split)")
    e.add_argument("--split", default="test", choices=list(SPLITS), help="the object's split")
    which = e.add_mutually_exclusive_group()
    which.add_argument("--seed", type=non_negative_int, default=None,
                       help="episode seed (unset: the protocol's seed of --repeat)")
    which.add_argument("--repeat", type=non_negative_int, default=None,
                       help="repetition of the protocol whose seed the episode uses (unset: 0)")
    e.add_argument("--planner", default="ggcnn", choices=PLANNERS, help="grasp planner of the episode")
    e.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE",
                   help="episode setting of multifinger.task.TaskConfig, as for evaluate (repeatable)")
    e.add_argument("--out", type=media_file, default=None,
                   help="file to write: .png (keyframe strip), .gif or .mp4 (unset: only with --gui)")
    e.add_argument("--fps", type=frame_rate, default=10, help="frames per simulated second")
    e.add_argument("--frames", type=keyframe_count, default=6, help="frames in a keyframe strip (.png)")
    e.add_argument("--gui", action="store_true", help="show the episode in PyBullet's window (needs a display)")
    e.set_defaults(func=_episode)


__all__ = ["EpisodeFrames", "FORMATS", "describe", "keyframe_indices", "register", "replay", "spec_from_options",
           "write_animation", "write_episode", "write_strip"]
