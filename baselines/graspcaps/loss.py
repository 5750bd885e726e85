"""The thesis' loss (its eq. 14, DESIGN §4), and the ablation's.

L = margin(capsule norms) + 0.0005 * MSE(reconstruction, points)
    + T * [MSE(quality) + q * (rotation loss + 0.001 * MSE(width)
                              + 0.05 * MSE(offset / 1 cm))]

Open points, resolved:
- **Points without a label.** Of a cloud's 1024 points only those a grasp was annealed on
  have a fitness (``annealed``); the quality MSE runs over them alone, since a point the
  labeller never tried is unknown, not bad. Rotation and width terms run over the kept
  grasps (``labelled``) and are weighted by their fitness q, as the thesis writes.
- **T** is 1 for the capsule of the true class; in training the heads read that capsule
  (see model.py), so T = 1 for every term that reaches them.
- **Rotation loss** is min(1 - |r . r^|, 1 - |r' . r^|) with r' = r rotated by pi about the
  grasp's x axis (the same physical grasp).
- **Ablation**: BCE with logits against one-hot classes in place of the margin loss.
- **Width unit**: the thesis gives the weight (0.001), not the unit. In metres (the tiny and
  cpu-small presets) a 2 cm error costs 4e-7, nothing beside the rotation term, and the width
  head may get no gradient; in millimetres (``width_unit = 0.001``) it costs 0.4 and takes
  over the first stage. The cpu and thesis presets measure it in centimetres (0.01: 0.004 for
  2 cm, beside the offset term)
  (docs/measurements/2026-12-18-thesis-1.4.0-baselines.md#the-yaw-frame-and-the-width-unit).
- **Scenes** (scene_loss): each point's class by cross-entropy, the table a class of its
  own, in place of the cloud's class (a scene has several); the rest as above.
- **Offset** (ours: the thesis' labels have none): the approach offset's squared error in
  centimetres, weighted 0.05, so that a 1 cm error costs what a 36 degree rotation error does
  in the rotation loss (1 - cos 18 degrees); our choice, not yet tuned by measurement.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

M_PLUS, M_MINUS, LAMBDA = 0.9, 0.1, 0.5
RECON_WEIGHT = 0.0005
WIDTH_WEIGHT = 0.001
OFFSET_WEIGHT = 0.05
OFFSET_UNIT = 0.01


def margin_loss(norms: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    t = F.one_hot(labels, norms.shape[1]).to(norms.dtype)
    pos = t * F.relu(M_PLUS - norms) ** 2
    neg = LAMBDA * (1 - t) * F.relu(norms - M_MINUS) ** 2
    return (pos + neg).sum(dim=1).mean()


def symmetric_rotation_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per point (..., 4) unit quaternions w first: min over the two symmetric targets."""
    # target * (0, 1, 0, 0): the same grasp turned by pi about its own x axis.
    w, x, y, z = target.unbind(-1)
    flipped = torch.stack([-x, w, z, -y], dim=-1)
    d1 = 1 - (pred * target).sum(-1).abs()
    d2 = 1 - (pred * flipped).sum(-1).abs()
    return torch.minimum(d1, d2)


def total_loss(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], capsules: bool,
               width_unit: float = 1.0) -> dict[str, torch.Tensor]:
    """The loss terms (and their sum, ``loss``) for a batch from GraspDataset; the width error
    is measured in ``width_unit`` metres (see the module's notes)."""
    labels = batch["class_id"]
    if capsules:
        cls = margin_loss(out["class_scores"], labels)
    else:
        target = F.one_hot(labels, out["class_scores"].shape[1]).to(out["class_scores"].dtype)
        cls = F.binary_cross_entropy_with_logits(out["class_scores"], target)
    recon = F.mse_loss(out["recon"], batch["points"])
    quality, grasp = grasp_terms(out, batch, width_unit)
    loss = cls + RECON_WEIGHT * recon + quality + grasp
    return {"loss": loss, "class": cls, "recon": recon, "quality": quality, "grasp": grasp}


def grasp_terms(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor],
                width_unit: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """The quality MSE at the annealed points and the fitness-weighted grasp terms at the
    kept ones (see the module), for a batch of clouds or of scenes."""
    annealed = batch["annealed"]
    kept = batch["labelled"]
    zero = out["quality"].sum() * 0
    quality = (F.mse_loss(out["quality"][annealed], batch["fitness"][annealed])
               if annealed.any() else zero)
    if kept.any():
        q = batch["fitness"][kept]
        rot = symmetric_rotation_loss(out["quaternion"][kept], batch["quaternion"][kept])
        width = ((out["width"][kept] - batch["width"][kept]) / width_unit) ** 2
        offset = ((out["offset"][kept] - batch["offset"][kept]) / OFFSET_UNIT) ** 2
        grasp = (q * (rot + WIDTH_WEIGHT * width + OFFSET_WEIGHT * offset)).mean()
    else:
        grasp = zero
    return quality, grasp


def scene_loss(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor],
               width_unit: float = 1.0) -> dict[str, torch.Tensor]:
    """The loss of a batch of clutter scenes (scenes.py): each point's class by cross-entropy
    (the table a class of its own, the last) in place of the cloud's class, the thesis'
    reconstruction and grasp terms as they are."""
    logits = out["point_class"]
    target = torch.where(batch["point_class"] < 0, logits.shape[-1] - 1, batch["point_class"])
    seg = F.cross_entropy(logits.reshape(-1, logits.shape[-1]).float(), target.reshape(-1))
    recon = F.mse_loss(out["recon"], batch["points"])
    quality, grasp = grasp_terms(out, batch, width_unit)
    loss = seg + RECON_WEIGHT * recon + quality + grasp
    return {"loss": loss, "class": seg, "recon": recon, "quality": quality, "grasp": grasp}
