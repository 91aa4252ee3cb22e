"""GG-CNN (RSS 2018) and GG-CNN2 (IJRR 2019) generative grasping networks.

Both map a ``(B, 1, 300, 300)`` normalised depth crop to four ``(B, 1, 300, 300)`` maps:
grasp quality, cos 2θ, sin 2θ and width (opening / 150 px).  The attribute names reproduce the
state-dict keys of the authors' code base so that their published state dicts load unchanged:

* :class:`GGCNN`  – ``conv1..conv3``, ``convt1..convt3`` and the four ``*_output`` heads
  (62,420 parameters).
* :class:`GGCNN2` – one ``features`` :class:`torch.nn.Sequential` (convolutions at indices
  0, 2, 5, 7, 10, 12, 15, 18) plus the four 1×1 ``*_output`` heads (66,676 parameters).

Layer shapes follow Morrison et al. 2018 and the authors' code (docs/sources.md, "GG-CNN"); the
implementation here is our own.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["GGCNN", "GGCNN2", "HEAD_NAMES", "count_parameters", "build_model"]

#: The four output heads, in the order ``forward`` returns them.
HEAD_NAMES = ("pos_output", "cos_output", "sin_output", "width_output")


def count_parameters(model: nn.Module) -> int:
    """Number of trainable scalars in ``model``."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def _transposed_conv_subpixel(x, weight, bias, stride: int, padding: int, output_padding: int, relu: bool = False):
    """``conv_transpose2d`` rewritten as an ordinary convolution followed by a pixel shuffle.

    For a transposed convolution whose kernel ``k`` is a multiple of its stride ``s`` every output
    phase ``(r_y, r_x)`` is an ordinary ``(k/s)×(k/s)`` correlation of the input with a subset of the
    (flipped) kernel taps.  Stacking the ``s²`` phases as channels and pixel-shuffling gives exactly
    the transposed convolution; on CPU this is about 3× faster than ``nn.ConvTranspose2d`` for
    GG-CNN's last 16→32, k9, s3 layer.  Gradients flow to the original ``(Cin, Cout, k, k)`` weight.
    """
    cin, cout, k, k2 = weight.shape
    s = stride
    if k != k2 or k % s:
        raise ValueError(f"sub-pixel rewrite needs a square kernel divisible by the stride, got {k}x{k2}/{s}")
    n = k // s
    # weight[ci, co, s*j + r_y, s*l + r_x]; tap j sits at input offset -j, i.e. correlation index n-1-j
    w6 = weight.reshape(cin, cout, n, s, n, s).flip(2).flip(4)
    wc = w6.permute(1, 3, 5, 0, 2, 4).reshape(cout * s * s, cin, n, n)
    z = F.conv2d(x, wc, bias.repeat_interleave(s * s), padding=n - 1)
    if relu:  # ReLU commutes with the shuffle and the crop; doing it first avoids a copy
        z = z.relu_()
    z = F.pixel_shuffle(z, s)
    h_out = (x.shape[-2] - 1) * s - 2 * padding + k + output_padding
    w_out = (x.shape[-1] - 1) * s - 2 * padding + k + output_padding
    return z[..., padding : padding + h_out, padding : padding + w_out]


def _heads_2x2_gemm(x: torch.Tensor, heads) -> tuple[torch.Tensor, ...]:
    """Evaluate several ``Cin→1``, 2×2, stride-1 heads at once as one GEMM plus four shifted sums."""
    w = torch.cat([h.weight for h in heads], 0)  # (4, C, 2, 2)
    b = torch.cat([h.bias for h in heads], 0)
    nh, c = w.shape[0], w.shape[1]
    wm = w.permute(2, 3, 0, 1).reshape(4 * nh, c)  # rows ordered (dy, dx, head)
    bsz, _, hgt, wid = x.shape
    z = torch.matmul(x.permute(0, 2, 3, 1), wm.t()).view(bsz, hgt, wid, 2, 2, nh)
    out = z[:, :-1, :-1, 0, 0] + z[:, :-1, 1:, 0, 1] + z[:, 1:, :-1, 1, 0] + z[:, 1:, 1:, 1, 1] + b
    out = out.permute(0, 3, 1, 2)
    return tuple(out[:, i : i + 1] for i in range(nh))


def _fusable(t: nn.ConvTranspose2d, heads) -> bool:
    """Whether :func:`_transposed_conv_relu_heads` applies to this layer and these heads."""
    k, s, p, op = t.kernel_size[0], t.stride[0], t.padding[0], t.output_padding[0]
    return (
        t.kernel_size[0] == t.kernel_size[1] and t.stride[0] == t.stride[1] and t.padding[0] == t.padding[1]
        and t.output_padding[0] == t.output_padding[1] and k % s == 0 and s >= 2 and op <= p
        and all(h.kernel_size == (2, 2) and h.stride == (1, 1) and h.padding == (0, 0) for h in heads)
    )


def _conv_relu(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, padding: int) -> torch.Tensor:
    """``relu(conv2d(x, w, b))``; without autograd on CPU, oneDNN's fused convolution + ReLU."""
    if not torch.is_grad_enabled() and x.device.type == "cpu":
        fused = getattr(torch.ops.mkldnn, "_convolution_pointwise", None)
        if fused is not None:
            try:
                return fused(x, w, b, [padding, padding], [1, 1], [1, 1], 1, "relu", [], "")
            except RuntimeError:  # an unsupported dtype/layout on this build: the plain path below
                pass
    return F.conv2d(x, w, b, padding=padding).relu_()


def _phase_weights(t: nn.ConvTranspose2d, heads, dt: torch.dtype):
    """The phase-stacked convolution weight, its bias, the heads' tap matrix and the heads' bias."""
    w = t.weight
    cin, cout, k, _ = w.shape
    s = t.stride[0]
    n = k // s
    # weight[ci, co, s*j + r_y, s*l + r_x]; tap j sits at input offset -j, i.e. correlation index n-1-j
    w6 = w.reshape(cin, cout, n, s, n, s).flip(2).flip(4)
    wc = w6.permute(3, 5, 1, 0, 2, 4).reshape(s * s * cout, cin, n, n)  # output channel = (r_y, r_x, c_out)
    hw = torch.cat([h.weight for h in heads], 0)  # (nh, c_out, 2, 2)
    wm = hw.permute(2, 3, 0, 1).reshape(-1, cout)  # rows ordered (d_y, d_x, head)
    return (wc.to(dt).contiguous(memory_format=torch.channels_last), t.bias.repeat(s * s).to(dt),
            wm.to(dt).contiguous(), torch.cat([h.bias for h in heads], 0))


def _transposed_conv_relu_heads(x, t: nn.ConvTranspose2d, heads, compute_dtype: torch.dtype | None = None, weights=None):
    """``heads(relu(t(x)))`` without building the 32-channel full-resolution feature map.

    The transposed convolution is computed phase by phase (as in :func:`_transposed_conv_subpixel`,
    phases stacked as channels ``(r_y, r_x, c_out)``) with the ReLU fused in.  Because the heads are
    linear, one GEMM then maps every coarse pixel's ``c_out`` features of every phase to the
    ``4·n_heads`` responses of the heads' 2×2 taps; only those (16 channels instead of 32) are
    pixel-shuffled (after a contiguous cast to float32: casting inside the strided
    copy is 5× slower), and four shifted sums finish the
    2×2 heads.  ``compute_dtype`` (e.g. ``torch.bfloat16``) runs the phase convolution and the GEMM in
    that dtype (oneDNN accumulates in float32; on CPUs with AMX/AVX512-BF16 this is several times
    faster); the tap sums and the outputs are float32.  ``weights``: a cached :func:`_phase_weights`.
    """
    cout, k = t.weight.shape[1], t.weight.shape[2]
    s, p, op = t.stride[0], t.padding[0], t.output_padding[0]
    n = k // s
    dt = compute_dtype or x.dtype
    wc, bc, wm, hb = weights if weights is not None else _phase_weights(t, heads, dt)
    z = _conv_relu(x.to(dt).contiguous(memory_format=torch.channels_last), wc, bc, n - 1)
    bsz, _, ci, cj = z.shape
    ntap = wm.shape[0]
    nh = ntap // 4
    # (ntap, B·ci·cj·s²) = wm @ zᵀ, i.e. memory (tap, b, i, j, r_y, r_x): the shuffle below moves runs of s
    taps = torch.matmul(wm, z.permute(0, 2, 3, 1).reshape(-1, cout).t()).to(x.dtype)  # contiguous cast: fast
    full = torch.empty(ntap, bsz, ci, s, cj, s, dtype=x.dtype, device=x.device)
    full.copy_(taps.view(ntap, bsz, ci, cj, s, s).permute(0, 1, 2, 4, 3, 5))
    # full[(d_y, d_x, head), b, Y, X]: Y = s·i + r_y is the uncropped row; the layer's output row is Y − p
    f = full.view(2, 2, nh, bsz, ci * s, cj * s)
    hh = (x.shape[-2] - 1) * s - 2 * p + k + op - 1  # heads' output rows (the 2×2 heads drop one)
    ww = (x.shape[-1] - 1) * s - 2 * p + k + op - 1
    out = f[0, 0, :, :, p : p + hh, p : p + ww] + hb.view(nh, 1, 1, 1)
    out += f[0, 1, :, :, p : p + hh, p + 1 : p + 1 + ww]
    out += f[1, 0, :, :, p + 1 : p + 1 + hh, p : p + ww]
    out += f[1, 1, :, :, p + 1 : p + 1 + hh, p + 1 : p + 1 + ww]
    return tuple(out[i].unsqueeze(1) for i in range(nh))


def _check_input(x: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"expected a torch.Tensor of shape (B, 1, H, W), got {type(x).__name__}")
    if x.ndim != 4 or x.shape[1] != 1:
        raise ValueError(f"expected a depth batch of shape (B, 1, H, W), got {tuple(x.shape)}")
    if not torch.is_floating_point(x):
        raise TypeError(f"expected a floating-point depth batch, got dtype {x.dtype}")


class _FourHeads(nn.Module):
    """Shared helpers: the four heads and the loss used in training."""

    def _heads(self, feats: torch.Tensor):
        return tuple(getattr(self, name)(feats) for name in HEAD_NAMES)

    @staticmethod
    def loss(pred, target) -> tuple[torch.Tensor, dict[str, float]]:
        """Sum of the four per-map MSE losses (GG-CNN's training loss).

        ``pred`` and ``target`` are 4-tuples (quality, cos 2θ, sin 2θ, width) of equal shapes.
        """
        parts = {n: F.mse_loss(p, t) for n, p, t in zip(("pos", "cos", "sin", "width"), pred, target)}
        total = parts["pos"] + parts["cos"] + parts["sin"] + parts["width"]
        return total, {k: float(v.detach()) for k, v in parts.items()}


class GGCNN(_FourHeads):
    """The original fully-convolutional GG-CNN (Morrison, Corke & Leitner, RSS 2018).

    Encoder ``300 → 100 → 50 → 25`` with strided convolutions, decoder ``25 → 50 → 100 → 301``
    with transposed convolutions (``output_padding=1``), and 2×2 heads that return ``300 × 300``.
    """

    def __init__(self, input_channels: int = 1) -> None:
        super().__init__()
        enc = [(input_channels, 32, 9, 3, 3), (32, 16, 5, 2, 2), (16, 8, 3, 2, 1)]
        dec = [(8, 8, 3, 2, 1), (8, 16, 5, 2, 2), (16, 32, 9, 3, 3)]
        for i, (cin, cout, k, s, p) in enumerate(enc, start=1):
            setattr(self, f"conv{i}", nn.Conv2d(cin, cout, kernel_size=k, stride=s, padding=p))
        for i, (cin, cout, k, s, p) in enumerate(dec, start=1):
            setattr(
                self,
                f"convt{i}",
                nn.ConvTranspose2d(cin, cout, kernel_size=k, stride=s, padding=p, output_padding=1),
            )
        for name in HEAD_NAMES:
            setattr(self, name, nn.Conv2d(32, 1, kernel_size=2))
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.xavier_uniform_(m.weight, gain=1.0)

    #: dtype of the last decoder layer's phase convolution in :meth:`forward` (None = float32);
    #: see :func:`_transposed_conv_relu_heads`.  Not part of the state dict.
    fast_dtype: torch.dtype | None = None

    def forward(self, x: torch.Tensor):
        """Fast path: mathematically identical to :meth:`forward_reference` (see module notes)."""
        _check_input(x)
        for layer in (self.conv1, self.conv2, self.conv3, self.convt1, self.convt2):
            x = F.relu(layer(x))
        t, heads = self.convt3, [getattr(self, n) for n in HEAD_NAMES]
        if _fusable(t, heads):
            return _transposed_conv_relu_heads(x, t, heads, self.fast_dtype, self._cached_phase_weights(t, heads))
        x = _transposed_conv_subpixel(x.contiguous(memory_format=torch.channels_last),
                                      t.weight, t.bias, t.stride[0], t.padding[0], t.output_padding[0], relu=True)
        return _heads_2x2_gemm(x, heads)

    def _cached_phase_weights(self, t, heads):
        """Re-arranged last-layer weights, cached while no gradient is recorded and no weight changed."""
        if torch.is_grad_enabled():
            return None  # training: rebuild every call so gradients reach the original parameters
        params = [t.weight, t.bias] + [q for h in heads for q in (h.weight, h.bias)]
        key = (self.fast_dtype, tuple((q.data_ptr(), q._version, q.device) for q in params))
        cache = self.__dict__.get("_phase_cache")
        if cache is None or cache[0] != key:
            with torch.no_grad():
                cache = (key, _phase_weights(t, heads, self.fast_dtype or t.weight.dtype))
            self.__dict__["_phase_cache"] = cache
        return cache[1]

    def forward_reference(self, x: torch.Tensor):
        """Straightforward layer-by-layer evaluation with ``nn.ConvTranspose2d`` (slow on CPU)."""
        _check_input(x)
        for layer in (self.conv1, self.conv2, self.conv3, self.convt1, self.convt2, self.convt3):
            x = F.relu(layer(x))
        return self._heads(x)


class GGCNN2(_FourHeads):
    """GG-CNN2 (Morrison, Corke & Leitner, IJRR 2019): dilated convolutions and bilinear upsampling.

    ``features`` is a plain :class:`~torch.nn.Sequential` so its indices match the published
    state dicts: two 16-channel conv pairs with 2×2 max-pooling (300 → 150 → 75), two dilated
    32-channel 5×5 convolutions (dilation 2 and 4), and two ×2 bilinear upsamplings each
    followed by a 3×3, 16-channel convolution (75 → 150 → 300).
    """

    def __init__(
        self,
        input_channels: int = 1,
        filter_sizes: tuple[int, int, int, int] = (16, 16, 32, 16),
        l3_k_size: int = 5,
        dilations: tuple[int, int] = (2, 4),
    ) -> None:
        super().__init__()
        f0, f1, f2, f3 = filter_sizes
        layers: list[nn.Module] = []

        def conv(cin, cout, k, dilation=1):
            layers.append(nn.Conv2d(cin, cout, kernel_size=k, padding=(k // 2) * dilation, dilation=dilation))
            layers.append(nn.ReLU(inplace=True))

        conv(input_channels, f0, 11)  # 0
        conv(f0, f0, 5)  # 2
        layers.append(nn.MaxPool2d(kernel_size=2, stride=2))  # 4
        conv(f0, f1, 5)  # 5
        conv(f1, f1, 5)  # 7
        layers.append(nn.MaxPool2d(kernel_size=2, stride=2))  # 9
        conv(f1, f2, l3_k_size, dilations[0])  # 10
        conv(f2, f2, l3_k_size, dilations[1])  # 12
        layers.append(nn.UpsamplingBilinear2d(scale_factor=2))  # 14
        conv(f2, f3, 3)  # 15
        layers.append(nn.UpsamplingBilinear2d(scale_factor=2))  # 17
        conv(f3, f3, 3)  # 18
        self.features = nn.Sequential(*layers)
        for name in HEAD_NAMES:
            setattr(self, name, nn.Conv2d(f3, 1, kernel_size=1))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight, gain=1.0)

    def forward(self, x: torch.Tensor):
        _check_input(x)
        return self._heads(self.features(x))


def build_model(arch: str = "ggcnn") -> nn.Module:
    """Construct an untrained network by name (``"ggcnn"`` or ``"ggcnn2"``)."""
    key = arch.lower().replace("-", "").replace("_", "")
    if key == "ggcnn":
        return GGCNN()
    if key == "ggcnn2":
        return GGCNN2()
    raise ValueError(f"unknown architecture {arch!r}; expected 'ggcnn' or 'ggcnn2'")
