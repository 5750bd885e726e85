"""The GraspCaps network (thesis §4.5, DESIGN §4) and the ablated network without capsules.

Choices where the thesis is open or contradicts itself:
- **Feature extractor**: four EdgeConv layers (64, 64, 128, 256 channels; the thesis text says
  both four and five: we follow DGCNN's four and its figure), k neighbours (20 at thesis
  size), their outputs concatenated (512) and mapped by a shared 1x1 convolution to
  ``emb`` channels, max-pooled to the 1024-vector.
- **256 units to 16 x 4 primary capsules**: the 256 sigmoid units are mapped by one linear
  layer to 16 x 4 = 64 values, reshaped to 16 capsules of 4 and squashed.
- **Routing by agreement** (Sabour et al.): 3 iterations, a weight (16 x 8 x 30 x 4) per
  primary-class capsule pair, initialised N(0, 0.5^2): smaller, the class capsules start near
  zero length and the margin loss stalls (docs/measurements/2026-12-16-graspcaps-choices.md).
- **Masking**: in training the true class' capsule is kept (as CapsNet does for its decoder),
  at inference the winner (largest norm); the others are zeroed. The heads read the flattened
  8 x 30 masked capsules.
- **Heads**: 512 -> 1024 -> out with leaky ReLU (0.2), out = 1024 x {3, 4, 1, 1}; the
  quaternion is normalised, the quality is a sigmoid (fitness lies in [0, 1]), the width a
  softplus (>= 0).
- **Ablation**: the same features; classes from a linear layer on the 1024-vector (logits,
  trained with BCE-with-logits against one-hot targets); the heads read the 1024-vector.
- **Approach offset** (ours: the thesis' labels have none): a fifth head gives each point's
  offset along the approach from the point to the grasp centre (metres, the dataset's
  ``approach_offset``), so that a fingertip grasp drawn back from its point, or a centre deeper
  than its point, can be expressed.

The thesis' heads are fully connected from one global vector to 1024 x {3, 4, 1, 1}: output
"point i" is tied to the index i, while the input's point order is arbitrary, so the faithful
network cannot make the grasp at a point depend on that point's surroundings. The per-point
variant (``pointwise=True``, the ``graspcaps-pointwise`` and ``ablated-pointwise`` baselines)
replaces the quaternion, quality, width and offset heads by one shared point-wise MLP (1x1
convolutions, as DGCNN's segmentation network) over each point's own EdgeConv features
concatenated with the heads' global input (the masked capsules, or the 1024-vector): permuting
the input points permutes its outputs. The reconstruction head stays global (it regularises the
capsules; a cloud's shape has no point order to keep). Feeding the per-point heads the
max-pooled vector as well (DGCNN segmentation's global feature) was measured worse
(docs/measurements/2026-12-16-graspcaps-choices.md).

``canonical_yaw`` (ours, the cpu preset): the cloud is turned about z to its principal axes
before the network and the rotations it predicts are turned back (``yaw_frame``); qualities,
widths and offsets do not depend on the turn.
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
    #: Turn each cloud about the vertical axis to its principal axes before the network and
    #: the predicted rotations (and reconstruction) back after (ours; off in the thesis
    #: preset). See ``yaw_frame``.
    canonical_yaw: bool = False
    #: Clutter scenes (scenes.py): the per-point heads also give each point's class, one of
    #: ``classes`` or the table (the segmentation the target task reads), and read every
    #: capsule (a scene holds several classes: none is the cloud's). Per-point networks only.
    segment: bool = False

    def __post_init__(self) -> None:
        from grasp_bench.api import ConfigError

        def whole(v: object, low: int, high: int) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and low <= v <= high

        sizes = {"points": (16, 100_000), "emb": (1, 65_536), "fc": (1, 65_536),
                 "primary": (1, 1024), "primary_dim": (1, 256), "classes": (1, 1000),
                 "class_dim": (1, 1024), "routing": (1, 100)}
        for name, (low, high) in sizes.items():
            if not whole(getattr(self, name), low, high):
                raise ConfigError(f"network setting {name} = {getattr(self, name)!r} must be a "
                                  f"whole number in {low}..{high}")
        if not whole(self.k, 1, self.points - 1):
            raise ConfigError(f"network setting k = {self.k!r} must be a whole number in "
                              f"1..points - 1 ({self.points - 1})")
        for name, count in (("channels", None), ("head_hidden", 2)):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and v and (count is None or len(v) == count)
                    and len(v) <= 16 and all(whole(c, 1, 65_536) for c in v)):
                raise ConfigError(f"network setting {name} = {v!r} must be "
                                  f"{count or '1 to 16'} whole numbers in 1..65536")
        for name in ("canonical_yaw", "segment"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"network setting {name} must be true or false")


def yaw_frame(points: torch.Tensor) -> torch.Tensor:
    """Each cloud's yaw (b,): the angle about z of the long principal axis of its points'
    x, y (closed form of the 2 x 2 covariance's eigenvector, in (-pi/2, pi/2]).

    Why: grasps are mostly set across an object's narrow axis, and the augmentation turns the
    clouds about z, so in the world frame the labels' rotations follow each cloud's yaw. On
    the kept grasps of the thesis dataset's test split the best single rotation is 50.3
    degrees from them in the world frame and 33.7 in this frame: a network that predicts in
    it starts from what the heuristic's rule gets (33.8), rather than having to learn yaw
    equivariance. A long axis is a line, not an arrow: clouds whose yaw lies near +-90 degrees
    can be turned either way (a half turn apart), which the network sees as two poses.
    """
    xy = points[..., :2] - points[..., :2].mean(dim=1, keepdim=True)
    cxx, cyy = (xy[..., 0] ** 2).mean(1), (xy[..., 1] ** 2).mean(1)
    cxy = (xy[..., 0] * xy[..., 1]).mean(1)
    return 0.5 * torch.atan2(2 * cxy, cxx - cyy)


def turn_about_z(x: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Points or vectors (b, n, 3) turned by yaw (b,) about z."""
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    return torch.stack([c * x[..., 0] - s * x[..., 1], s * x[..., 0] + c * x[..., 1],
                        x[..., 2]], dim=-1)


def quat_turn_about_z(q: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Quaternions (b, n, 4), w first, premultiplied by the turn of yaw (b,) about z."""
    c, s = torch.cos(yaw / 2)[:, None], torch.sin(yaw / 2)[:, None]
    w, x, y, z = q.unbind(-1)
    return torch.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], dim=-1)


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

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The global vector (batch, emb) and each point's EdgeConv features (batch,
        sum(channels), points)."""
        outs = []
        for layer in self.layers:
            x = layer(x)
            outs.append(x)
        local = torch.cat(outs, dim=1)
        return self.mix(local).max(dim=-1)[0], local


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


class PointHead(nn.Module):
    """A shared point-wise MLP: (b, inp, n) -> (b, out, n)."""

    def __init__(self, inp: int, hidden: tuple[int, int], out: int):
        super().__init__()
        self.net = nn.Sequential(nn.Conv1d(inp, hidden[0], 1), nn.LeakyReLU(0.2),
                                 nn.Conv1d(hidden[0], hidden[1], 1), nn.LeakyReLU(0.2),
                                 nn.Conv1d(hidden[1], out, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.net(x)
        return out


class GraspNet(nn.Module):
    """GraspCaps (``capsules=True``) or the ablated network, with the thesis' global heads or
    per-point ones (``pointwise``). forward returns a dict: ``class_scores`` (b, 8) (capsule
    norms, or logits), ``recon`` (b, points, 3), ``quaternion`` (b, points, 4) unit,
    ``quality`` (b, points) in [0, 1], ``width`` (b, points) >= 0, ``offset`` (b, points)
    metres."""

    def __init__(self, cfg: NetConfig, capsules: bool = True, pointwise: bool = False):
        super().__init__()
        self.cfg = cfg
        self.capsules = capsules
        self.pointwise = pointwise
        self.features = Features(cfg)
        if capsules:
            self.caps = Capsules(cfg)
            head_in = cfg.classes * cfg.class_dim
        else:
            self.classifier = nn.Linear(cfg.emb, cfg.classes)
            head_in = cfg.emb
        n = cfg.points
        self.recon = Head(head_in, cfg.head_hidden, 3 * n)
        if cfg.segment and not pointwise:
            raise ValueError("segment needs the per-point heads")
        if pointwise:
            # quaternion 4, quality 1, width 1, offset 1 per point (and a scene's classes).
            self.point = PointHead(sum(cfg.channels) + head_in, cfg.head_hidden,
                                   7 + (cfg.classes + 1 if cfg.segment else 0))
        else:
            self.quat = Head(head_in, cfg.head_hidden, 4 * n)
            self.quality = Head(head_in, cfg.head_hidden, n)
            self.width = Head(head_in, cfg.head_hidden, n)
            self.offset = Head(head_in, cfg.head_hidden, n)

    @property
    def name(self) -> str:
        """The baseline's name: graspcaps or ablated, -pointwise for per-point heads."""
        return ("graspcaps" if self.capsules else "ablated") + (
            "-pointwise" if self.pointwise else "")

    def _input(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The points the network reads, and the yaw they were turned by (or None)."""
        if not self.cfg.canonical_yaw:
            return points, None
        with torch.no_grad():
            yaw = yaw_frame(points.float()).to(points.dtype)
        return turn_about_z(points, -yaw), yaw

    def classify(self, points: torch.Tensor) -> torch.Tensor:
        """The class scores (b, 8) alone, without the heads (prediction's votes)."""
        feat, _ = self.features(self._input(points)[0].transpose(1, 2))
        out: torch.Tensor = (self.caps(feat).norm(dim=-1) if self.capsules
                             else self.classifier(feat))
        return out

    def forward(self, points: torch.Tensor, labels: torch.Tensor | None = None
                ) -> dict[str, torch.Tensor]:
        """points (b, n, 3) normalised; ``labels`` (b,) picks the kept capsule in training."""
        points, yaw = self._input(points)
        feat, local = self.features(points.transpose(1, 2))
        if self.capsules:
            v = self.caps(feat)
            scores = v.norm(dim=-1)
            if self.cfg.segment:
                head_in = v.flatten(1)
            else:
                keep = labels if labels is not None else scores.argmax(dim=1)
                mask = F.one_hot(keep, self.cfg.classes).to(v.dtype).unsqueeze(-1)
                head_in = (v * mask).flatten(1)
        else:
            scores = self.classifier(feat)
            head_in = feat
        b, n = points.shape[0], points.shape[1]
        recon = self.recon(head_in).view(b, self.cfg.points, 3)
        if self.pointwise:
            g = head_in.unsqueeze(-1).expand(-1, -1, local.shape[-1])
            o = self.point(torch.cat([local, g], dim=1)).transpose(1, 2)  # (b, n, 7 [+ 9])
            q, quality, width, offset = o[..., :4], o[..., 4], o[..., 5], o[..., 6]
            point_class = o[..., 7:]
        else:
            q = self.quat(head_in).view(b, n, 4)
            quality, width = self.quality(head_in), self.width(head_in)
            offset = self.offset(head_in)
        q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        if yaw is not None:  # back to the frame the cloud came in
            q, recon = quat_turn_about_z(q, yaw), turn_about_z(recon, yaw)
        out = {"class_scores": scores, "recon": recon, "quaternion": q,
               "quality": torch.sigmoid(quality), "width": F.softplus(width),
               "offset": offset}
        if self.cfg.segment:
            out["point_class"] = point_class  # (b, n, classes + 1) logits, the table last
        return out
