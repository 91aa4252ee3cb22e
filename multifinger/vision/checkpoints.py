"""Loading and saving GG-CNN weights: our state dicts and the published formats.

Accepted files
--------------
* a plain state dict (``{"conv1.weight": tensor, ...}``) — our shipped format and the authors'
  ``*_statedict.pt`` files; read with ``torch.load(weights_only=True)``;
* a dict wrapping one (``{"state_dict": ...}`` / ``{"model": ...}``, e.g. our training checkpoints);
* a whole pickled model, as the authors published their Cornell/Jacquard weights: the pickle names
  ``models.ggcnn.GGCNN`` or ``models.ggcnn2.GGCNN2`` from their repository, which is *not* installed.
  These are read with ``torch.load(weights_only=False, pickle_module=<restricted module>)``: the
  restricted :class:`pickle.Unpickler` maps those two names to :class:`~.models.GGCNN` /
  :class:`~.models.GGCNN2` and allows only ``torch.*``, ``collections.OrderedDict`` and a few
  builtins; anything else is refused with an error naming the class.  Only the parameters are
  taken from the unpickled object and loaded into a freshly built model.

Errors are :class:`CheckpointError` (a ``ValueError``) naming the file and, for a mismatch, the
missing / unexpected keys and the differing shapes.
"""

from __future__ import annotations

import io
import os
import pickle
import types
from collections import OrderedDict
from pathlib import Path

import torch
from torch import nn

from .models import GGCNN, GGCNN2

__all__ = [
    "CheckpointError",
    "SHIPPED_WEIGHTS",
    "load_state_dict_file",
    "load_model",
    "save_state_dict",
    "infer_arch",
    "restricted_pickle_module",
]

SHIPPED_WEIGHTS = Path(__file__).resolve().parent / "weights" / "ggcnn_sim.pt"

_CLASS_MAP = {
    ("models.ggcnn", "GGCNN"): GGCNN,
    ("models.ggcnn2", "GGCNN2"): GGCNN2,
    ("multifinger.vision.models", "GGCNN"): GGCNN,
    ("multifinger.vision.models", "GGCNN2"): GGCNN2,
}
_ALLOWED_BUILTINS = {"set", "frozenset", "slice", "list", "dict", "tuple", "int", "float", "bool"}


class CheckpointError(ValueError):
    """A weights file that cannot be read or does not fit the network."""


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        cls = _CLASS_MAP.get((module, name))
        if cls is not None:
            return cls
        if module == "collections" and name == "OrderedDict":
            return OrderedDict
        if module in ("builtins", "__builtin__") and name in _ALLOWED_BUILTINS:
            import builtins

            return getattr(builtins, name)
        if module == "torch" or module.startswith("torch."):
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to unpickle {module}.{name}: not a torch/GG-CNN class")


def restricted_pickle_module() -> types.ModuleType:
    """A module object usable as ``torch.load(..., pickle_module=...)`` with the restricted unpickler."""
    mod = types.ModuleType("multifinger_restricted_pickle")
    mod.Unpickler = _RestrictedUnpickler

    def load(file, **kwargs):
        return _RestrictedUnpickler(file, **kwargs).load()

    def loads(data, **kwargs):
        return load(io.BytesIO(data), **kwargs)

    mod.load, mod.loads = load, loads
    mod.__dict__.update({"UnpicklingError": pickle.UnpicklingError, "HIGHEST_PROTOCOL": pickle.HIGHEST_PROTOCOL})
    return mod


def _params_of_module_object(obj: nn.Module) -> "OrderedDict[str, torch.Tensor]":
    """Parameters and buffers of an unpickled module, read from its raw ``__dict__`` (robust to old torch)."""
    out: "OrderedDict[str, torch.Tensor]" = OrderedDict()

    def walk(m, prefix):
        d = m.__dict__
        for k, v in (d.get("_parameters") or {}).items():
            if v is not None:
                out[prefix + k] = v.detach().clone()
        for k, v in (d.get("_buffers") or {}).items():
            if v is not None:
                out[prefix + k] = v.detach().clone()
        for k, sub in (d.get("_modules") or {}).items():
            if sub is not None:
                walk(sub, prefix + k + ".")

    walk(obj, "")
    return out


def _as_state_dict(obj, path) -> "OrderedDict[str, torch.Tensor]":
    if isinstance(obj, nn.Module):
        return _params_of_module_object(obj)
    if isinstance(obj, dict):
        for key in ("state_dict", "model_state_dict", "model"):
            if key in obj and isinstance(obj[key], (dict, nn.Module)):
                return _as_state_dict(obj[key], path)
        if obj and all(isinstance(k, str) for k in obj) and all(isinstance(v, torch.Tensor) for v in obj.values()):
            return OrderedDict(obj)
    raise CheckpointError(f"{path}: holds a {type(obj).__name__}, not a GG-CNN state dict or model")


def load_state_dict_file(path: str | os.PathLike) -> "OrderedDict[str, torch.Tensor]":
    """Read any accepted weights file (see module notes) and return its state dict."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: weights file not found")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as first:  # not a plain tensor pickle: maybe a whole-model pickle
        try:
            obj = torch.load(path, map_location="cpu", weights_only=False, pickle_module=restricted_pickle_module())
        except Exception as second:
            raise CheckpointError(
                f"{path}: not a readable GG-CNN weights file ({type(second).__name__}: {second}; "
                f"safe load said {type(first).__name__}: {str(first).splitlines()[0] if str(first) else ''})"
            ) from second
    return _as_state_dict(obj, path)


def infer_arch(state_dict) -> str:
    """``"ggcnn"`` or ``"ggcnn2"`` from the keys of a state dict."""
    keys = set(state_dict)
    if "conv1.weight" in keys or "convt3.weight" in keys:
        return "ggcnn"
    if any(k.startswith("features.") for k in keys):
        return "ggcnn2"
    raise CheckpointError(f"cannot tell the architecture from keys {sorted(keys)[:6]}...")


def _load_into(model: nn.Module, sd, path) -> None:
    own = model.state_dict()
    missing = [k for k in own if k not in sd]
    unexpected = [k for k in sd if k not in own]
    shapes = [f"{k}: file {tuple(sd[k].shape)} vs model {tuple(own[k].shape)}" for k in own if k in sd and sd[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing keys {missing}")
        if unexpected:
            parts.append(f"unexpected keys {unexpected}")
        if shapes:
            parts.append("shape mismatches [" + "; ".join(shapes) + "]")
        raise CheckpointError(f"{path}: does not fit {type(model).__name__}: " + ", ".join(parts))
    model.load_state_dict(sd, strict=True)


def load_model(path: str | os.PathLike | None = None, arch: str | None = None, map_location="cpu") -> nn.Module:
    """Build the network for ``path`` (default: the shipped sim weights) and load it, in eval mode."""
    path = Path(path) if path is not None else SHIPPED_WEIGHTS
    sd = load_state_dict_file(path)
    name = (arch or infer_arch(sd)).lower()
    model = {"ggcnn": GGCNN, "ggcnn2": GGCNN2}.get(name)
    if model is None:
        raise CheckpointError(f"{path}: unknown architecture {arch!r}")
    m = model()
    _load_into(m, sd, path)
    return m.to(map_location).eval()


def save_state_dict(model: nn.Module, path: str | os.PathLike) -> Path:
    """Save ``model``'s parameters as a plain state dict (our shipped format)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sd = OrderedDict((k, v.detach().cpu().clone()) for k, v in model.state_dict().items())
    torch.save(sd, path)
    return path
