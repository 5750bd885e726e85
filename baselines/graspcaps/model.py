"""The GraspCaps network (thesis §4.5, DESIGN §4) and the ablated network without capsules.

Choices where the thesis is open or contradicts itself:
- **Feature extractor**: four EdgeConv layers (64, 64, 128, 256 channels; the thesis text says
  both four and five: we follow DGCNN's four and its figure), k neighbours (20 at thesis
  size), their outputs concatenated (512) and mapped by a shared 1x1 convolution to
  ``emb`` channels, max-pooled to the 1024-vector.
- **256 units to 16 x 4 primary capsules**: the 256 sigmoid units are mapped by one linear
  layer to 16 x 4 = 64 values, reshaped to 16 capsules of 4 and squashed.
- **Routing by agreement** (Sabour et al.): 3 iterations, a weight (16 x 8 x 30 x 4) per
  primary-class capsule pair, initialised N(0, 0.5^2): at 0.05 the class capsules started
  near zero length and the margin loss stalled (tiny preset, 30 epochs: 25 % train accuracy
  against 81 %).
- **Masking**: in training the true class' capsule is kept (as CapsNet does for its decoder),
  at inference the winner (largest norm); the others are zeroed. The heads read the flattened
  8 x 30 masked capsules.
- **Heads**: 512 -> 1024 -> out with leaky ReLU (0.2), out = 1024 x {3, 4, 1, 1}; the
  quaternion is normalised, the quality is a sigmoid (fitness lies in [0, 1]), the width a
  softplus (>= 0).
- **Ablation**: the same features; classes from a linear layer on the 1024-vector (logits,
  trained with BCE-with-logits against one-hot targets); the heads read the 1024-vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .edgeconv import EdgeConv


@dataclass(frozen=True)
class NetConfig:
    points: int = 1024
    k: int = 20
    channels: tuple[int, ...] = (64, 64, 128, 256)
    emb: int = 1024
    fc: int = 256
    primary: int = 16
    primary_dim: int = 4
    classes: int = 8
    class_dim: int = 30
    routing: int = 3
    head_hidden: tuple[int, int] = (512, 1024)


class Features(nn.Module):
    """DGCNN feature extractor: (batch, 3, points) -> (batch, emb)."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        layers, c = [], 3
        for out in cfg.channels:
            layers.append(EdgeConv(c, out, cfg.k))
            c = out
        self.layers = nn.ModuleList(layers)
        self.mix = nn.Sequential(nn.Conv1d(sum(cfg.channels), cfg.emb, 1, bias=False),
                                 nn.BatchNorm1d(cfg.emb), nn.LeakyReLU(0.2))

    def set_fast(self, fast: bool) -> None:
        for layer in self.layers:
            assert isinstance(layer, EdgeConv)
            layer.fast = fast

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = []
        for layer in self.layers:
            x = layer(x)
            outs.append(x)
        return self.mix(torch.cat(outs, dim=1)).max(dim=-1)[0]


def squash(s: torch.Tensor, dim: int = -1) -> torch.Tensor:
    n2 = (s**2).sum(dim=dim, keepdim=True)
    return n2 / (1 + n2) * s / torch.sqrt(n2 + 1e-9)


class Capsules(nn.Module):
    """256 sigmoid units -> 16 primary capsules of 4 -> routing -> 8 class capsules of 30."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.fc = nn.Linear(cfg.emb, cfg.fc)
        self.primary = nn.Linear(cfg.fc, cfg.primary * cfg.primary_dim)
        self.W = nn.Parameter(0.5 * torch.randn(cfg.primary, cfg.classes, cfg.class_dim,
                                                 cfg.primary_dim))

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        c = self.cfg
        u = squash(self.primary(torch.sigmoid(self.fc(feat))).view(-1, c.primary,
                                                                   c.primary_dim))
        u_hat = torch.einsum("pcdq,bpq->bpcd", self.W, u)  # (b, primary, classes, dim)
        logits = torch.zeros(u_hat.shape[:3], device=feat.device, dtype=feat.dtype)
        for it in range(c.routing):
            coupling = logits.softmax(dim=2)
            v = squash((coupling.unsqueeze(-1) * u_hat).sum(dim=1))  # (b, classes, dim)
            if it < c.routing - 1:
                logits = logits + (u_hat * v.unsqueeze(1)).sum(-1)
        return v


class Head(nn.Module):
    def __init__(self, inp: int, hidden: tuple[int, int], out: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(inp, hidden[0]), nn.LeakyReLU(0.2),
                                 nn.Linear(hidden[0], hidden[1]), nn.LeakyReLU(0.2),
                                 nn.Linear(hidden[1], out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class GraspNet(nn.Module):
    """GraspCaps (``capsules=True``) or the ablated network. forward returns a dict:
    ``class_scores`` (b, 8) (capsule norms, or logits), ``recon`` (b, points, 3),
    ``quaternion`` (b, points, 4) unit, ``quality`` (b, points) in [0, 1], ``width`` (b,
    points) >= 0."""

    def __init__(self, cfg: NetConfig, capsules: bool = True):
        super().__init__()
        self.cfg = cfg
        self.capsules = capsules
        self.features = Features(cfg)
        if capsules:
            self.caps = Capsules(cfg)
            head_in = cfg.classes * cfg.class_dim
        else:
            self.classifier = nn.Linear(cfg.emb, cfg.classes)
            head_in = cfg.emb
        n = cfg.points
        self.recon = Head(head_in, cfg.head_hidden, 3 * n)
        self.quat = Head(head_in, cfg.head_hidden, 4 * n)
        self.quality = Head(head_in, cfg.head_hidden, n)
        self.width = Head(head_in, cfg.head_hidden, n)

    def forward(self, points: torch.Tensor, labels: torch.Tensor | None = None
                ) -> dict[str, torch.Tensor]:
        """points (b, n, 3) normalised; ``labels`` (b,) picks the kept capsule in training."""
        feat = self.features(points.transpose(1, 2))
        if self.capsules:
            v = self.caps(feat)
            scores = v.norm(dim=-1)
            keep = labels if labels is not None else scores.argmax(dim=1)
            mask = F.one_hot(keep, self.cfg.classes).to(v.dtype).unsqueeze(-1)
            head_in = (v * mask).flatten(1)
        else:
            scores = self.classifier(feat)
            head_in = feat
        b, n = points.shape[0], self.cfg.points
        q = self.quat(head_in).view(b, n, 4)
        return {"class_scores": scores, "recon": self.recon(head_in).view(b, n, 3),
                "quaternion": q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8),
                "quality": torch.sigmoid(self.quality(head_in)),
                "width": F.softplus(self.width(head_in))}
