"""Where the fingertips go when the free gripper closes at a given wrist height (no object in reach).

For each finger command F, the wrist goes to the height (palm base above the table, Eq. 8's range), the
four fingers close with F for 2 s, and the table prints the tip spheres' centre height above the table and
their distance from the wrist axis (means over the four fingers, which agree to the micrometre):

    python scripts/finger_reach.py                  # at Eq. 8's lowest height, 11 cm, and at 15 cm
    python scripts/finger_reach.py --heights 0.12
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pybullet as pb  # noqa: E402

from multifinger.scene import GraspScene  # noqa: E402

COMMANDS_RAD = (0.0, 0.1, 0.2, 0.3, 0.4)
WRIST_XY_M = (0.45, -0.10)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--heights", type=float, nargs="+", default=[0.11, 0.15], help="wrist heights (m)")
    args = p.parse_args(argv)
    sc = GraspScene()
    lo, hi = sc.config.wrist_height_min_m, sc.config.wrist_height_max_m
    bad = [h for h in args.heights if not lo <= h <= hi]
    if bad:
        p.error(f"--heights {bad}: expected values in Eq. 8's range [{lo}, {hi}] m")
    sc.reset(0, seed=0)
    pb.resetBasePositionAndOrientation(sc.object_body, [0.3, 0.3, 0.05], [0, 0, 0, 1], physicsClientId=sc.client)
    x, y = WRIST_XY_M
    print(f"{'wrist height m':>15}{'F rad':>7}{'tip height cm':>15}{'tip radius cm':>15}")
    for h in args.heights:
        for f in COMMANDS_RAD:
            sc.command_fingers([0.0] * 4)
            sc.move_wrist(x, y, hi, 0.0)
            sc.advance(1.0)
            sc.move_wrist(x, y, h, 0.0)
            sc.command_fingers([f] * 4)
            sc.advance(2.0)
            tips = sc.tip_positions()
            r = np.hypot(tips[:, 0] - x, tips[:, 1] - y)
            print(f"{h:>15.3f}{f:>7.1f}{100 * tips[:, 2].mean():>15.2f}{100 * r.mean():>15.2f}")
    sc.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
