"""Options of the GG-CNN commands, declared once for ``multifinger vision train | evaluate | show``
(:mod:`multifinger.vision.cli`) and for ``python -m multifinger.vision.train | evaluate | show``."""

from __future__ import annotations

import argparse
from pathlib import Path

from multifinger.cli import Parser, existing_file, non_negative_int, object_id, positive_float, positive_int

_DEFAULT_WEIGHTS = "the shipped weights, multifinger/vision/weights/ggcnn_sim.pt"


def add_train_args(p: argparse.ArgumentParser) -> None:
    """Options of GG-CNN training (:func:`multifinger.vision.train.train`)."""
    p.add_argument("--out", default=str(Path(__file__).resolve().parent / "weights" / "ggcnn_sim.pt"),
                   help="weights file to write (a checkpoint .ckpt and a summary .json go beside it)")
    p.add_argument("--n-images", type=positive_int, default=1200, help="rendered, labelled training images")
    p.add_argument("--epochs", type=positive_int, default=5, help="passes over the training images")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of data generation and training")
    p.add_argument("--batch-size", type=positive_int, default=8, help="images per Adam step")
    p.add_argument("--lr", type=positive_float, default=1e-3, help="Adam learning rate")
    p.add_argument("--arch", default="ggcnn", choices=["ggcnn", "ggcnn2"], help="network architecture")
    p.add_argument("--cache-dir", default=None, help="folder of the rendered data shards (unset: the default cache)")
    p.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads")


def add_evaluate_args(p: argparse.ArgumentParser) -> None:
    """Options of the GG-CNN evaluation (:func:`multifinger.vision.evaluate.evaluate`)."""
    p.add_argument("--weights", type=existing_file, default=None, help=f"GG-CNN weights (unset: {_DEFAULT_WEIGHTS})")
    p.add_argument("--n-objects", type=positive_int, default=None, help="only the first N test objects (unset: all 100)")
    p.add_argument("--seed", type=non_negative_int, default=1000, help="scene seed offset (scene seed = this + object id)")
    p.add_argument("--no-execute", action="store_true", help="skip the parallel-jaw lifts (metrics (a), (c), (d) only)")
    p.add_argument("--precision", choices=["fp32", "bf16", "auto"], default="fp32",
                   help="GG-CNN last-layer precision of the evaluated planner (both are timed regardless)")
    p.add_argument("--out", default=None, help="also write the JSON result to this file")


def add_show_args(p: argparse.ArgumentParser) -> None:
    """Options of the Fig. 4-like picture (:func:`multifinger.vision.show.show`)."""
    p.add_argument("--object", type=object_id, required=True, help="object id (train or test split)")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--weights", type=existing_file, default=None, help=f"GG-CNN weights (unset: {_DEFAULT_WEIGHTS})")


def standalone_parser(module: str, description: str, add_args) -> Parser:
    """The parser of ``python -m multifinger.vision.<module>``: the options ``add_args`` declares."""
    p = Parser(prog=f"python -m multifinger.vision.{module}", description=description)
    add_args(p)
    return p
