import torch

from multifinger.vision.models import GGCNN, GGCNN2, count_parameters, build_model


def test_parameter_counts():
    assert count_parameters(GGCNN()) == 62420
    assert count_parameters(GGCNN2()) == 66676


def test_state_dict_keys():
    keys = {k.rsplit(".", 1)[0] for k in GGCNN().state_dict()}
    assert keys == {"conv1", "conv2", "conv3", "convt1", "convt2", "convt3", "pos_output", "cos_output", "sin_output", "width_output"}
    keys2 = {k.rsplit(".", 1)[0] for k in GGCNN2().state_dict()}
    feats = {f"features.{i}" for i in (0, 2, 5, 7, 10, 12, 15, 18)}
    assert keys2 == feats | {"pos_output", "cos_output", "sin_output", "width_output"}
    assert tuple(GGCNN().state_dict()["convt3.weight"].shape) == (16, 32, 9, 9)
    assert tuple(GGCNN2().state_dict()["features.12.weight"].shape) == (32, 32, 5, 5)


def test_output_shapes_and_fast_path_matches_reference():
    torch.manual_seed(0)
    m = GGCNN().eval()
    x = torch.randn(2, 1, 300, 300)
    with torch.no_grad():
        fast = m(x)
        ref = m.forward_reference(x)
    for a, b in zip(fast, ref):
        assert a.shape == (2, 1, 300, 300)
        assert torch.allclose(a, b, atol=1e-5)
    with torch.no_grad():
        out2 = GGCNN2().eval()(x[:1])
    assert [tuple(o.shape) for o in out2] == [(1, 1, 300, 300)] * 4


def test_fast_path_gradients_match_reference():
    torch.manual_seed(1)
    m = GGCNN()
    x = torch.randn(1, 1, 60, 60)
    sum(o.sum() for o in m(x)).backward()
    g_fast = m.convt3.weight.grad.clone()
    m.zero_grad()
    sum(o.sum() for o in m.forward_reference(x)).backward()
    assert torch.allclose(g_fast, m.convt3.weight.grad, rtol=1e-4, atol=1e-5)


def test_bad_input_raises():
    import pytest

    m = GGCNN()
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        m(torch.zeros(1, 3, 300, 300))
    with pytest.raises(TypeError, match="floating"):
        m(torch.zeros(1, 1, 300, 300, dtype=torch.int64))
    with pytest.raises(ValueError, match="unknown architecture"):
        build_model("resnet")


def test_fused_last_layer_matches_float64_reference_at_both_precisions():
    # independent truth: the plain ConvTranspose2d + 2x2 Conv2d stack evaluated in float64
    torch.manual_seed(3)
    m = GGCNN().eval()
    x = torch.randn(1, 1, 300, 300)
    ref = m.double().forward_reference(x.double())
    m = m.float()
    with torch.inference_mode():
        m.fast_dtype = None
        fp32 = m(x)
        m.fast_dtype = torch.bfloat16
        bf16 = m(x)
        m.fast_dtype = None
        again = m(x)  # the weight cache must follow fast_dtype back
    for f, b, a, r in zip(fp32, bf16, again, ref):
        scale = float(r.abs().max())
        assert f.dtype == torch.float32 and b.dtype == torch.float32
        assert float((f.double() - r).abs().max()) < 1e-5 * max(scale, 1.0)
        assert torch.equal(f, a)
        err = float((b.double() - r).abs().max())
        assert 1e-7 < err < 2e-2 * max(scale, 1.0)  # bfloat16 really ran, and stayed within ~1 %


def test_weight_cache_follows_weight_updates():
    torch.manual_seed(4)
    m = GGCNN().eval()
    x = torch.randn(1, 1, 60, 60)
    with torch.no_grad():
        before = m(x)[0].clone()
        m.pos_output.bias.add_(1.0)  # in-place update: the cached tap weights must be rebuilt
        after = m(x)[0]
    assert torch.allclose(after, before + 1.0, atol=1e-5)
