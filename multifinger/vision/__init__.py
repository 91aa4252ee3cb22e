"""Vision-based grasp planning: GG-CNN (and GG-CNN2) re-implemented for the PyBullet wrist camera.

Main entry points (import lazily from the submodules to keep ``import multifinger`` light):

* :class:`multifinger.vision.planner.GGCNNPlanner` – ``plan(frame, k=5) -> list[Grasp]``
* :class:`multifinger.vision.base.GeometricPlanner` – naive principal-axis baseline
* :func:`multifinger.vision.base.grasps_to_array` – fixed-size ``(k, 4)`` block plus mask
* :func:`multifinger.vision.train.train`, :func:`multifinger.vision.evaluate.evaluate`,
  :func:`multifinger.vision.show.show`

See docs/vision.md.
"""

from .base import GeometricPlanner, Grasp, GraspPlanner, grasps_to_array

__all__ = ["Grasp", "GraspPlanner", "GeometricPlanner", "grasps_to_array", "GGCNNPlanner"]


def __getattr__(name):
    if name == "GGCNNPlanner":
        from .planner import GGCNNPlanner

        return GGCNNPlanner
    raise AttributeError(name)
