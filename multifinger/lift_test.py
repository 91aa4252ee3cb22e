"""The foundation lift test: the synergy's descend and close over each object (yaw 0), then lift 15 cm and hold."""

from __future__ import annotations

import json
import time


from multifinger.actions import SynergyConfig, synergy_close_and_lift
from multifinger.config import SceneConfig
from multifinger.objects import load_split
from multifinger.scene import GraspScene

LIFT_M = 0.15  # ours: lift 15 cm, well above the 5 cm freeze height of the protocol
HOLD_S = 0.5  # hold before counting
HELD_MIN_M = 0.10  # an object still 10 cm up after the hold counts as held


def lift_test(n_objects: int = 20, command_rad: float = 0.2, finger_reach_m: float = 0.08,
              config: SceneConfig | None = None, seed: int = 0) -> dict:
    """Run the lift on every ``len(test)/n_objects``-th test object; return per-object results and the count."""
    scene = GraspScene(config)
    test = load_split("test")
    step = max(1, len(test) // n_objects)
    chosen = test[::step][:n_objects]
    rows = []
    t0, sim = time.perf_counter(), 0.0
    cfg = scene.config
    syn = SynergyConfig(close_command_rad=command_rad, finger_reach_m=finger_reach_m, close_time_s=1.0)
    for entry in chosen:
        c = scene.reset(entry, seed=seed + entry.object_id).centre_m
        synergy_close_and_lift(scene, c[0], c[1], 0.0, syn, approach_h_m=cfg.wrist_height_max_m + 0.02, lift_by_m=LIFT_M)
        scene.advance(HOLD_S)
        dh = scene.lift_height_m()
        rows.append({"object_id": entry.object_id, "lift_m": round(dh, 4), "held": bool(dh > HELD_MIN_M)})
        sim += scene.sim_time_s
    wall = time.perf_counter() - t0
    scene.close()
    held = sum(r["held"] for r in rows)
    return {"held": held, "n": len(rows), "objects": rows, "wall_s": round(wall, 2), "sim_time_s": round(sim, 4),
            "real_time_factor_incl_resets": round(sim / wall, 2)}


def main(n_objects: int = 20, config: SceneConfig | None = None) -> dict:
    """Print one line per object, then a JSON summary."""
    res = lift_test(n_objects, config=config)
    for r in res["objects"]:
        print(f"object {r['object_id']:3d}  lift {100 * r['lift_m']:6.1f} cm  {'HELD' if r['held'] else '-'}")
    print(f"held {res['held']} / {res['n']}")
    print(json.dumps({k: v for k, v in res.items() if k != "objects"}))
    return res
