"""Usage: edgeconv_speed.py [BATCH] [VOTES]. GraspCaps at thesis size (k = 20, 1024 points,
EdgeConv 64-64-128-256) on this CPU, fast against reference EdgeConv in the same run:
inference samples per second with test-time voting (1 + VOTES forward passes a sample, the
thesis' 7 votes by default) and training-step samples per second (forward, loss, backward,
Adam step); targets: inference at least 3x faster, training faster. ``--smoke``: 128 points a
cloud, a batch of 2 (unless BATCH is given) and no votes (unless VOTES is given), in seconds."""

from __future__ import annotations

import json
import os
import sys
import time

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import torch

from baselines.graspcaps.loss import total_loss
from baselines.graspcaps.model import GraspNet, NetConfig


def _batch(b: int, n: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {"points": torch.rand(b, n, 3, generator=g) * 2 - 1,
            "class_id": torch.randint(0, 8, (b,), generator=g),
            "quaternion": torch.nn.functional.normalize(torch.randn(b, n, 4, generator=g), dim=-1),
            "width": torch.rand(b, n, generator=g) * 0.1, "fitness": torch.rand(b, n, generator=g),
            "offset": torch.rand(b, n, generator=g) * 0.02,
            "labelled": torch.rand(b, n, generator=g) < 0.1,
            "annealed": torch.rand(b, n, generator=g) < 0.12}


def main(batch: int = 16, votes: int = 7, points: int = 1024) -> None:
    torch.manual_seed(0)
    cfg = NetConfig(points=points)
    net = GraspNet(cfg)
    data = _batch(batch, cfg.points)
    res: dict[str, dict[str, float]] = {}
    for mode in ("reference", "fast"):
        net.features.set_fast(mode == "fast")
        net.eval()
        with torch.no_grad():
            net(data["points"][:2])  # warm-up
            t0 = time.perf_counter()
            for _ in range(1 + votes):
                net(data["points"])
            infer = time.perf_counter() - t0
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=1e-5)
        t0 = time.perf_counter()
        out = net(data["points"], data["class_id"])
        total_loss(out, data, True)["loss"].backward()
        opt.step()
        opt.zero_grad()
        step = time.perf_counter() - t0
        res[mode] = {"inference_samples_per_s": batch / infer,
                     "train_samples_per_s": batch / step}
        print(f"{mode:>9}: inference {batch / infer:.2f} samples/s ({1 + votes} passes each), "
              f"training {batch / step:.2f} samples/s")
    ratio_i = res["fast"]["inference_samples_per_s"] / res["reference"]["inference_samples_per_s"]
    ratio_t = res["fast"]["train_samples_per_s"] / res["reference"]["train_samples_per_s"]
    print(f"fast / reference: inference {ratio_i:.2f}x, training {ratio_t:.2f}x")
    print(json.dumps({"benchmark": "edgeconv_speed", "cores": os.cpu_count(),
                      "torch_threads": torch.get_num_threads(), "batch": batch,
                      "points": cfg.points, "k": cfg.k, "votes": votes,
                      **{f"{m}_{k}": round(v, 3) for m, r in res.items() for k, v in r.items()},
                      "inference_speedup": round(ratio_i, 2), "train_speedup": round(ratio_t, 2),
                      "target_inference_speedup": 3.0}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [int(x) for x in sys.argv[1:] if x != "--smoke"]
    batch, votes = (a + ([2, 0] if smoke else [16, 7])[len(a):])[:2]
    main(batch, votes, points=128 if smoke else 1024)
