import sys
import types

import pytest
import torch

from multifinger.vision.checkpoints import CheckpointError, load_model, load_state_dict_file, save_state_dict
from multifinger.vision.models import GGCNN, GGCNN2


def _same(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_state_dict_roundtrip(tmp_path):
    torch.manual_seed(0)
    m = GGCNN()
    p = save_state_dict(m, tmp_path / "w.pt")
    assert _same(load_model(p), m)
    torch.save({"state_dict": GGCNN2().state_dict()}, tmp_path / "w2.pt")
    assert isinstance(load_model(tmp_path / "w2.pt"), GGCNN2)


def test_corrupt_file_names_the_file(tmp_path):
    p = tmp_path / "broken.pt"
    p.write_bytes(b"this is not a checkpoint")
    with pytest.raises(CheckpointError, match="broken.pt"):
        load_model(p)
    with pytest.raises(CheckpointError, match="not found"):
        load_model(tmp_path / "missing.pt")


def test_mismatched_state_dict_names_keys_and_shapes(tmp_path):
    sd = GGCNN().state_dict()
    sd["conv1.weight"] = torch.zeros(16, 1, 9, 9)
    del sd["width_output.bias"]
    sd["extra.weight"] = torch.zeros(1)
    torch.save(sd, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError) as e:
        load_model(tmp_path / "bad.pt")
    msg = str(e.value)
    assert "bad.pt" in msg and "width_output.bias" in msg and "extra.weight" in msg and "conv1.weight" in msg
    assert "(16, 1, 9, 9)" in msg and "(32, 1, 9, 9)" in msg


def _pickle_whole_model(tmp_path, modname, clsname, base):
    fake = types.ModuleType(modname)
    cls = type(clsname, (base,), {})
    cls.__module__ = modname
    cls.__qualname__ = clsname
    setattr(fake, clsname, cls)
    parent = types.ModuleType(modname.split(".")[0])
    setattr(parent, modname.split(".")[1], fake)
    saved = {k: sys.modules.get(k) for k in (parent.__name__, modname)}
    sys.modules[parent.__name__], sys.modules[modname] = parent, fake
    try:
        torch.manual_seed(3)
        model = cls()
        path = tmp_path / f"{clsname}.pt"
        torch.save(model, path)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    return model, path


def test_whole_model_pickle_without_original_repo(tmp_path):
    model, path = _pickle_whole_model(tmp_path, "models.ggcnn", "GGCNN", GGCNN)
    assert "models.ggcnn" not in sys.modules
    loaded = load_model(path)
    assert type(loaded) is GGCNN and _same(loaded, model)
    model2, path2 = _pickle_whole_model(tmp_path, "models.ggcnn2", "GGCNN2", GGCNN2)
    loaded2 = load_model(path2)
    assert type(loaded2) is GGCNN2 and _same(loaded2, model2)


def test_pickle_with_foreign_class_is_refused(tmp_path):
    _, path = _pickle_whole_model(tmp_path, "evil.payload", "Thing", GGCNN)
    with pytest.raises(CheckpointError, match="evil.payload"):
        load_state_dict_file(path)
