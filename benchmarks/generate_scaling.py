"""Usage: generate_scaling.py [PRESETS] [MODES] [--plot PNG] [--also JSON] [--smoke].

How the cost of `generate` grows with the dataset and with the workers: each preset
(default ``tiny,small,thesis``; clutter presets such as ``clutter-small`` too) generated from
scratch in each mode (default ``1,2,dask2``: one local worker, two, and a two-worker local
Dask cluster), its wall time, stage times and content hash (the same in every mode, or the
run fails), and every job's CPU time in the one-worker run.

From those: the cost per cloud (core-seconds, one worker), the parallel efficiency of each
mode (T1 / (workers x Tw)), and what a 64-core cluster would take for a dataset 10 times the
largest preset: each stage's measured jobs, ten times over, scheduled longest first on 64
workers, plus the parent's own work (its CPU time less the jobs', one worker) ten times.
The plot (default docs/generate_scaling.png): time against clouds, and against workers with
the efficiency. ``--also JSON``: an earlier run's output (its last JSON line), whose presets join
the table and the plot. ``--smoke``: the tiny preset cut to one cloud a class (as
generate_speed.py's smoke run cuts it) on one worker, no plot. Prints one JSON object on its
last line.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
from grasp_bench.data.runner import Runner
from grasp_bench.objects.catalogue import Catalogue

ROOT = Path(__file__).resolve().parents[1]
#: The cluster the estimate is for, and how much larger its dataset is.
CLUSTER_CORES = 64
SCALE = 10
#: What --smoke cuts a preset to: one cloud a class, 4 grasps annealed for 3 steps.
SMOKE_CUT = {"per_class": 1, "n_grasps": 4, "iterations": 3, "robust_k": 1,
             "verify_candidates": 1}


class _Timed:
    """A job wrapped to return its result with the CPU and wall seconds it took."""

    def __init__(self, fn: Any):
        self.fn = fn

    def __call__(self, job: Any) -> tuple[Any, float, float]:
        c0, t0 = time.process_time(), time.perf_counter()
        out = self.fn(job)
        return out, time.process_time() - c0, time.perf_counter() - t0


class TimingRunner(Runner):
    """A Runner that records each job's CPU seconds, by stage (the map's description)."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.job_s: dict[str, list[float]] = {}

    def map(self, fn: Any, jobs: Any, desc: str) -> list[Any]:
        timed = super().map(_Timed(fn), jobs, desc)
        self.job_s.setdefault(desc, []).extend(c for _, c, _ in timed)
        return [out for out, _, _ in timed]


def _generate(preset: str, runner: Runner, out: str, cut: dict[str, Any]) -> dict[str, Any]:
    """Generate ``preset`` into ``out`` with ``runner``; its summary, content hash added."""
    from grasp_bench.data.h5io import read_attrs

    cat = Catalogue.load()
    if preset.startswith("clutter"):
        from grasp_bench.data.scene_recipe import load_scene_generate_config
        from grasp_bench.data.scenes import generate_scenes

        path, s = generate_scenes(cat, load_scene_generate_config(preset), out, runner=runner)
        s["clouds"] = sum(s["scenes"].values())  # scenes, by split and layout
    else:
        from grasp_bench.data.generate import generate
        from grasp_bench.data.recipe import load_generate_config

        cfg = dataclasses.replace(load_generate_config(preset), **cut)
        path, s = generate(cat, cfg, out, runner=runner)
    s["content_hash"] = read_attrs(path)["content_hash"]
    return s


def _runner(mode: str) -> tuple[TimingRunner, Any]:
    """The runner of ``mode`` ("1", "2", "dask2") and the cluster to close after, if any."""
    if mode.startswith("dask"):
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=int(mode[4:]), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return TimingRunner(client=Client(cluster)), cluster
    return TimingRunner(workers=int(mode)), None


def run_mode(preset: str, mode: str, cut: dict[str, Any]) -> dict[str, Any]:
    runner, cluster = _runner(mode)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            s = _generate(preset, runner, tmp, cut)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        if cluster is not None:
            runner.client.close()
            cluster.close()
    workers = int(mode.removeprefix("dask"))
    print(f"{preset} on {mode}: {wall:.1f} s, {s['clouds']} clouds, stages {s['stage_s']}",
          flush=True)
    return {"wall_s": round(wall, 2), "parent_cpu_s": round(cpu, 2), "workers": workers,
            "clouds": int(s["clouds"]),
            "stage_s": s["stage_s"], "content_hash": s["content_hash"],
            "job_cpu_s": {k: [round(x, 4) for x in v] for k, v in runner.job_s.items()}}


def makespan(costs: list[float], workers: int) -> float:
    """Longest-first greedy schedule of ``costs`` on ``workers``: when the last one ends."""
    ends = [0.0] * workers
    for c in sorted(costs, reverse=True):
        heapq.heapreplace(ends, ends[0] + c)
    return max(ends)


def cluster_estimate(one: dict[str, Any]) -> dict[str, float]:
    """A SCALE-times dataset on CLUSTER_CORES workers, from one worker's measured jobs (CPU
    seconds; with one worker they run in the parent, whose CPU time less theirs is its own)."""
    jobs = one["job_cpu_s"]
    job_total = sum(sum(v) for v in jobs.values())
    parent = max(one["parent_cpu_s"] - job_total, 0.0)
    stages = {k: makespan(v * SCALE, CLUSTER_CORES) for k, v in jobs.items()}
    return {"jobs_core_s": round(job_total * SCALE, 1), "parent_s": round(parent * SCALE, 1),
            "stage_makespan_s": {k: round(v, 1) for k, v in stages.items()},
            "wall_s": round(sum(stages.values()) + parent * SCALE, 1),
            "clouds": one["clouds"] * SCALE}


def _workers(mode: str) -> int:
    return int(mode.removeprefix("dask"))


def plot(rows: dict[str, dict[str, Any]], path: Path) -> None:
    """Time against clouds (a line a mode) and against workers (a line a preset, each point
    labelled with its parallel efficiency), from the JSON rows of the presets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {p: {m: v for m, v in r.items() if m in ("1", "2") or m.startswith("dask")}
            for p, r in rows.items()}
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for mode in sorted({m for r in runs.values() for m in r}):
        name = (f"{mode} worker{'s' * (mode != '1')}" if not mode.startswith("dask")
                else f"Dask, {mode[4:]} workers")
        colour = None
        # A clutter scene is one capture of five objects: its own line, dashed.
        for clutter in (False, True):
            pts = sorted((r[mode]["clouds"], r[mode]["wall_s"]) for p, r in runs.items()
                         if mode in r and p.startswith("clutter") == clutter)
            if pts:
                line, = a.plot(*zip(*pts, strict=True), marker="o", color=colour,
                               linestyle="--" if clutter else "-",
                               label=f"{name}{', clutter scenes' if clutter else ''}")
                colour = line.get_color()
    a.set(xscale="log", yscale="log", xlabel="clouds (clutter: scenes)",
          ylabel="wall time (s)", title="generate: time against clouds")
    a.legend(fontsize=8)
    for preset, r in runs.items():
        if "1" not in r:
            continue
        pts = sorted((_workers(m), v["wall_s"], m) for m, v in r.items())
        local = [p for p in pts if not p[2].startswith("dask")]
        line, = b.plot([p[0] for p in local], [p[1] for p in local], marker="o", label=preset)
        dask = [p for p in pts if p[2].startswith("dask")]
        b.plot([p[0] for p in dask], [p[1] for p in dask], marker="s", linestyle="none",
               markerfacecolor="none", color=line.get_color())
        for w, t, m in pts:
            eff = r["1"]["wall_s"] / (w * t)
            on_dask = m.startswith("dask")
            b.annotate(f"{eff:.0%}{' Dask' if on_dask else ''}", (w, t), fontsize=8,
                       textcoords="offset points", xytext=(6, 4 if on_dask else -11))
    b.set(yscale="log", xlabel="workers (squares: a local Dask cluster)",
          ylabel="wall time (s)", xticks=[1, 2], xlim=(0.8, 2.4),
          title="against workers (parallel efficiency)")
    b.legend(loc="center", bbox_to_anchor=(0.45, 0.62))
    fig.suptitle(f"grasp_bench generate on {os.cpu_count()} cores")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(presets: list[str], modes: list[str], plot_path: Path | None, smoke: bool = False,
         also: list[Path] | None = None) -> None:
    """Run, summarise, plot; ``also``: earlier runs' JSON lines whose presets join the table,
    the estimate and the plot (a preset run here replaces theirs)."""
    runs: dict[str, dict[str, dict[str, Any]]] = {}
    for preset in presets:
        runs[preset] = {m: run_mode(preset, m, SMOKE_CUT if smoke else {}) for m in modes}
        hashes = {r["content_hash"] for r in runs[preset].values()}
        if len(hashes) != 1:
            sys.exit(f"{preset}: the modes gave different datasets: {sorted(hashes)}")
    out: dict[str, Any] = {"benchmark": "generate_scaling", "cores": os.cpu_count(),
                           "presets": presets, "modes": modes, "same_bytes_every_mode": True}
    for earlier in also or []:
        prev = json.loads([line for line in earlier.read_text().splitlines()
                           if line.startswith("{")][-1])
        out.update({p: prev[p] for p in prev["presets"] if p not in presets})
        out["presets"] = [*prev["presets"], *presets]
        if "cluster_estimate" in prev:
            out["cluster_estimate"] = prev["cluster_estimate"]
    for preset, r in runs.items():
        row: dict[str, Any] = {m: {k: v[k] for k in ("wall_s", "clouds", "stage_s",
                                                     "content_hash")} for m, v in r.items()}
        if "1" in r:
            one = r["1"]
            row["core_s_per_cloud"] = round(one["wall_s"] / one["clouds"], 3)
            row["efficiency"] = {m: round(one["wall_s"] / (v["workers"] * v["wall_s"]), 3)
                                 for m, v in r.items()}
        out[preset] = row
    largest = max((p for p in presets if "1" in runs[p]), key=lambda p: runs[p]["1"]["clouds"],
                  default=None)
    held = out.get("cluster_estimate", {}).get("clouds", 0) / SCALE
    if largest and runs[largest]["1"]["clouds"] > held:
        out["cluster_estimate"] = {"from": largest, "cores": CLUSTER_CORES, "scale": SCALE,
                                   **cluster_estimate(runs[largest]["1"])}
    out["presets"] = list(dict.fromkeys(out["presets"]))
    if plot_path is not None:
        plot({p: out[p] for p in out["presets"]}, plot_path)
        out["plot"] = str(plot_path)
    print(json.dumps(out))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    smoke = "--smoke" in sys.argv
    png = None
    if "--plot" in sys.argv:
        png = Path(sys.argv[sys.argv.index("--plot") + 1])
        args.remove(str(png))
    elif not smoke:
        png = ROOT / "docs" / "generate_scaling.png"
    also = []
    while "--also" in sys.argv:
        k = sys.argv.index("--also")
        also.append(Path(sys.argv[k + 1]))
        args.remove(sys.argv[k + 1])
        del sys.argv[k:k + 2]
    main(["tiny"] if smoke else (args[0].split(",") if args else ["tiny", "small", "thesis"]),
         ["1"] if smoke else (args[1].split(",") if len(args) > 1 else ["1", "2", "dask2"]),
         None if smoke else png, smoke, also)
