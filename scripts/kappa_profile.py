"""Curvature and torsion profile of the closed soft fingers, free and closed on an object.

For a finger command F (default 0.2 rad) this prints and plots, for each of the 4 fingers and each of
the 10 segment points (the joint-frame origins, base -> tip), the kappa and tau the agent observes
(``GraspScene.curvature_torsion``, paper Eq. 1-4):

* free: reset on the object, wrist left at the 0.35 m capture pose (fingers far above the object),
  close to F and simulate 1 s;
* contact: ``bench.grasp_pose`` (descend over the object, close to F, 1 s), then hold 0.5 s; the
  figure shows the mean over the hold with a +-1 std band, since a finger in contact chatters.

The analytic free-finger value is drawn for reference: bend joints every second segment, each turned
by F, put the bend-joint points on a circle of radius R = l / sin(F/2) (chord 2 l), so kappa ~ 1/R.

Usage (from the repository root):

    python scripts/kappa_profile.py [--object 300] [--command 0.2] [--out docs/figures/kappa_tau_profile.png]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from multifinger.bench import grasp_pose  # noqa: E402
from multifinger.scene import GraspScene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def free_profile(scene: GraspScene, object_id: int, command: float) -> dict:
    scene.reset(object_id, seed=0)
    scene.command_fingers([command] * 4)
    scene.advance(1.0)
    kappa, tau = scene.curvature_torsion()
    bend, side = scene.gripper.joint_angles()
    contacts = scene.object_in_contact_with_gripper()
    return dict(kappa=kappa, tau=tau, bend=bend, side=side, contact=contacts)


def contact_profile(scene: GraspScene, object_id: int, command: float, hold_s: float = 0.5) -> dict:
    grasp_pose(scene, object_id, seed=object_id)  # closes with F = 0.2
    if command != 0.2:
        scene.command_fingers([command] * 4)
        scene.advance(1.0)
    k_end, t_end = scene.curvature_torsion()
    bend, side = scene.gripper.joint_angles()
    ks, ts, sides = [], [], []
    for _ in range(int(round(hold_s / scene.dt))):
        scene.step(1)
        k, t = scene.curvature_torsion()
        ks.append(k), ts.append(t), sides.append(scene.gripper.joint_angles()[1])
    ks, ts, sides = np.array(ks), np.array(ts), np.array(sides)
    return dict(kappa=k_end, tau=t_end, bend=bend, side=side, contact=scene.object_in_contact_with_gripper(),
                kappa_mean=ks.mean(0), kappa_std=ks.std(0), tau_median=np.median(ts, 0),
                tau_q=(np.quantile(ts, 0.16, 0), np.quantile(ts, 0.84, 0)), max_side_hold=np.abs(sides).max((0, 2)))


def _table(name: str, a: np.ndarray, fmt: str = "{:9.3g}") -> str:
    rows = [f"{name:<10}" + "".join(f"{'p' + str(i):>10}" for i in range(a.shape[1]))]
    for f in range(a.shape[0]):
        rows.append(f"  finger {f}" + "".join(" " + fmt.format(x) for x in a[f]))
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--object", type=int, default=300)
    ap.add_argument("--command", type=float, default=0.2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "kappa_tau_profile.png")
    args = ap.parse_args(argv)

    scene = GraspScene()
    cfg = scene.config
    ell = cfg.gripper.segment_length_m
    inv_r = math.sin(abs(args.command) / 2) / ell
    free = free_profile(scene, args.object, args.command)
    cont = contact_profile(scene, args.object, args.command)
    scene.close()

    print(f"config: dt = {cfg.physics.time_step_s:.5f} s, solver iterations = {cfg.physics.solver_iterations}, "
          f"bend/side torque limits = {cfg.gripper.bend_torque_limit_nm}/{cfg.gripper.side_torque_limit_nm} N m")
    print(f"F = {args.command} rad, segment length {ell} m: analytic 1/R = sin(F/2)/l = {inv_r:.4f} 1/m")
    print(f"\nFREE close (object {args.object} out of reach, in contact: {free['contact']})")
    print(_table("kappa", free["kappa"]))
    print(_table("tau", free["tau"]))
    interior = free["kappa"][:, 2:-2]
    print(f"interior kappa (p2..p7): mean {interior.mean():.4f} 1/m, min {interior.min():.4f}, max {interior.max():.4f};"
          f" |tau| interior (p3..p6) max {np.abs(free['tau'][:, 3:-3]).max():.2e} 1/m;"
          f" |tau| at p0 max {np.abs(free['tau'][:, 0]).max():.3g} 1/m")
    print(f"bend angles max |err| {np.abs(free['bend'] - args.command).max():.2e} rad, side max |angle| "
          f"{np.abs(free['side']).max():.2e} rad")
    print(f"\nCONTACT (bench.grasp_pose on object {args.object}, in contact: {cont['contact']})")
    print(_table("kappa", cont["kappa"]))
    print(_table("tau", cont["tau"]))
    print(_table("bend", cont["bend"], "{:9.4f}"))
    print(_table("side", cont["side"], "{:9.4f}"))
    print(_table("kappa mean", cont["kappa_mean"]))
    print(_table("kappa std", cont["kappa_std"]))
    print(_table("tau median", cont["tau_median"]))
    print("max |side| per finger over the 0.5 s hold:", np.round(cont["max_side_hold"], 4).tolist())

    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True)
    idx = np.arange(free["kappa"].shape[1])
    for f in range(4):
        ax = axes[0, f]
        ax.axhline(inv_r, color="0.5", ls=":", label="1/R (analytic)")
        ax.plot(idx, free["kappa"][f], "o-", color="tab:blue", label="free")
        m, s = cont["kappa_mean"][f], cont["kappa_std"][f]
        ax.fill_between(idx, m - s, m + s, color="tab:red", alpha=0.2)
        ax.plot(idx, m, "s-", color="tab:red", label=f"on object {args.object} (mean ±1σ, 0.5 s)")
        ax.set_title(f"finger {f}")
        ax.set_ylabel("κ (1/m)") if f == 0 else None
        ax = axes[1, f]
        ax.plot(idx, free["tau"][f], "o-", color="tab:blue", label="free")
        lo, hi = cont["tau_q"][0][f], cont["tau_q"][1][f]
        ax.fill_between(idx, lo, hi, color="tab:red", alpha=0.2)
        ax.plot(idx, cont["tau_median"][f], "s-", color="tab:red", label="on object (median, 16-84 %)")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("segment point (0 = root)")
        ax.set_ylabel("τ (1/m, symlog)") if f == 0 else None
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle(f"Curvature and torsion along the fingers, F = {args.command} rad "
                 f"(free vs closed on object {args.object}); python scripts/kappa_profile.py")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"\nsaved {args.out}")
    summary = dict(command=args.command, object=args.object, inv_r=inv_r,
                   free_kappa=np.round(free["kappa"], 4).tolist(), free_tau=np.round(free["tau"], 4).tolist(),
                   contact_kappa=np.round(cont["kappa"], 4).tolist(), contact_tau=np.round(cont["tau"], 4).tolist())
    print(json.dumps({"free_interior_kappa_mean": round(float(interior.mean()), 4), "inv_r": round(inv_r, 4)}))
    return summary


if __name__ == "__main__":
    main()
