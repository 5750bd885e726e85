"""EdgeConv (DGCNN), in two exactly equivalent forms.

One layer: for each point i and each of its k nearest neighbours j (in the layer's input
feature space), the edge feature is h(x_j - x_i, x_i) = W1 (x_j - x_i) + W2 x_i, then batch
norm, leaky ReLU, and the max over the k edges.

- ``reference``: the straightforward way, gathering the (batch, 2C, points, k) edge tensor.
- ``fast``: the same function with less memory traffic. The linear map splits as
  W1 x_j + (W2 - W1) x_i, so both parts are computed per point and only the first is
  gathered, channels last (whole rows); the second is added after the max. In eval mode
  batch norm is a per-channel affine map a z + b and leaky ReLU is monotonic increasing, so
  max_j LReLU(a z_j + b) = LReLU(a max_j z_j + b) where a >= 0 and LReLU(a min_j z_j + b)
  where a < 0: the max is taken over the raw edges first (one max, with the channels of
  negative scale negated). In training mode batch norm needs the statistics of every edge,
  so only the first lever applies. The neighbour search is fused into one pass and left
  unsorted (every use of the neighbours is order-free, a max); on 3-D input (the first
  layer) it is a k-d tree.
"""

from __future__ import annotations

import torch
from torch import nn


def knn(x: torch.Tensor, k: int) -> torch.Tensor:
    """Indices (batch, points, k) of each point's k nearest neighbours (itself included) in
    feature space; x is (batch, channels, points)."""
    inner = -2 * torch.matmul(x.transpose(2, 1), x)
    sq = torch.sum(x**2, dim=1, keepdim=True)
    neg_dist = -sq - inner - sq.transpose(2, 1)
    return neg_dist.topk(k=k, dim=-1)[1]


def knn_fast(x: torch.Tensor, k: int) -> torch.Tensor:
    """The same neighbours as ``knn`` (up to floating-point ties), with one fused pass over
    the (points x points) matrix: a row's ranking by -|x_i - x_j|^2 is its ranking by
    2 x_i . x_j - |x_j|^2, since |x_i|^2 is the same along the row."""
    sq = torch.sum(x**2, dim=1, keepdim=True)  # (b, 1, n)
    score = torch.baddbmm(-sq, x.transpose(2, 1), x, alpha=2.0)
    return score.topk(k=k, dim=-1, sorted=False)[1]


def knn_xyz(x: torch.Tensor, k: int) -> torch.Tensor:
    """The same neighbours for 3-D points (the first layer's input) from a k-d tree per
    cloud (scipy), cheaper on a CPU than the full (points x points) matrix."""
    import numpy as np
    from scipy.spatial import cKDTree

    pts = x.detach().transpose(1, 2).cpu().numpy()
    idx = np.stack([cKDTree(p).query(p, k=k, workers=-1)[1] for p in pts])
    return torch.as_tensor(idx, device=x.device)


def _gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (batch, C, N) gathered at idx (batch, N, k): (batch, C, N, k)."""
    b, c, n = x.shape
    k = idx.shape[-1]
    flat = idx.reshape(b, 1, n * k).expand(b, c, n * k)
    return torch.gather(x, 2, flat).reshape(b, c, n, k)


class EdgeConv(nn.Module):
    """One EdgeConv layer: in_ch -> out_ch channels, k neighbours, leaky ReLU slope 0.2."""

    def __init__(self, in_ch: int, out_ch: int, k: int):
        super().__init__()
        self.k = k
        self.conv = nn.Conv2d(2 * in_ch, out_ch, kernel_size=1, bias=False)
        self.bn = nn.BatchNorm2d(out_ch)
        self.act = nn.LeakyReLU(0.2)
        self.fast = True

    def reference(self, x: torch.Tensor, idx: torch.Tensor | None = None) -> torch.Tensor:
        idx = knn(x, self.k) if idx is None else idx
        neighbours = _gather(x, idx)
        centre = x.unsqueeze(-1).expand_as(neighbours)
        edges = torch.cat([neighbours - centre, centre], dim=1)
        return self.act(self.bn(self.conv(edges))).max(dim=-1)[0]

    def fast_forward(self, x: torch.Tensor, idx: torch.Tensor | None = None) -> torch.Tensor:
        if idx is None:
            idx = knn_xyz(x, self.k) if x.shape[1] == 3 and x.device.type == "cpu" else (
                knn_fast(x, self.k))
        b, c, n = x.shape
        w = self.conv.weight[:, :, 0, 0]  # (out, 2 in)
        w1, w2 = w[:, :c], w[:, c:]
        rows = (idx + torch.arange(b, device=x.device).view(b, 1, 1) * n).reshape(-1)
        per_centre = torch.einsum("oc,bcn->bon", w2 - w1, x)  # (W2 - W1) x_i
        if self.training:
            per_nb = torch.einsum("oc,bcn->bno", w1, x).reshape(b * n, -1)
            nb = per_nb.index_select(0, rows).view(b, n, idx.shape[-1], -1)
            z = nb.permute(0, 3, 1, 2) + per_centre.unsqueeze(-1)  # (b, out, n, k)
            return self.act(self.bn(z)).max(dim=-1)[0]
        bn = self.bn
        assert bn.running_var is not None and bn.running_mean is not None
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        shift = bn.bias - bn.running_mean * scale
        # Channels whose scale is negative want the min over neighbours: negate them, take
        # one max, negate back.
        sign = torch.where(scale >= 0, 1.0, -1.0).to(x.dtype)
        per_nb = torch.einsum("oc,bcn->bno", w1 * sign[:, None], x).reshape(b * n, -1)
        nb = per_nb.index_select(0, rows).view(b, n, idx.shape[-1], -1)  # channels last
        # per_centre is the same for every neighbour: it is added after the max.
        extreme = nb.amax(dim=2).transpose(1, 2) * sign.view(1, -1, 1) + per_centre
        return self.act(extreme * scale.view(1, -1, 1) + shift.view(1, -1, 1))

    def forward(self, x: torch.Tensor, idx: torch.Tensor | None = None) -> torch.Tensor:
        return self.fast_forward(x, idx) if self.fast else self.reference(x, idx)
