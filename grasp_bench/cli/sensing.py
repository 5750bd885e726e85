"""The command of the sensing stage: ``capture`` (a simulated Kinect capture of one object, or
a real capture run through the same preprocessing)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from grasp_bench.cli.base import main
from grasp_bench.cli.options import catalogue_option, out_dir, preset_option, seed_option
from grasp_bench.errors import GraspBenchError


@main.command("capture")
@click.argument("name", required=False)
@catalogue_option
@seed_option("Seed of the capture.")
@out_dir("Folder for cloud.ply, depth.png, view.png and capture.json.", required=True)
@preset_option("Capture preset name (default: the thesis' ideal Gazebo sensor; kinect: a real "
               "Kinect's noise, the default with --real) or a TOML file.")
@click.option("--real", "real", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Run a real capture (PLY/PCD cloud or 16-bit depth PNG) through the chain.")
@click.option("--intrinsics", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="JSON intrinsics for a depth PNG (fx, fy, cx, cy, width, height, "
                   "depth_scale).")
@click.option("--camera-pose", "camera_pose_file", type=click.Path(dir_okay=False,
              path_type=Path), default=None,
              help="JSON world-from-camera pose {\"matrix\": 4x4}, for clouds in the camera "
                   "frame and depth images (default: the rig's Kinect).")
def capture_cmd(name: str | None, catalogue_dir: Path | None, seed: int, out_dir: Path,
                preset: str | None, real: Path | None, intrinsics: Path | None,
                camera_pose_file: Path | None) -> None:
    """Capture catalogue object NAME with the simulated Kinect, or a real file with --real."""
    from grasp_bench.sensing import capture as cap

    # Real depth is noisy: its default preprocessing is the Kinect preset's (4 mm table cut).
    cfg = cap.load_capture_config(preset or ("kinect" if real is not None else "default"))
    if real is not None:
        if name is not None:
            raise GraspBenchError("give either an object NAME or --real FILE, not both")
        pose = cap.read_pose(camera_pose_file) if camera_pose_file else None
        if real.suffix.lower() == ".png":
            if intrinsics is None:
                raise GraspBenchError(f"{real}: a depth PNG needs --intrinsics FILE.json")
            raw, _ = cap.read_depth_png(real, intrinsics, cfg.camera, pose)
            pose_used = pose
        else:
            raw = cap.read_cloud_file(real, pose)
            pose_used = pose
        processed = cap.process_real(raw, cfg, seed, pose_used)
        meta = cap.capture_meta(None, processed, cfg, {"source": str(real), "seed": seed})
        cap.write_outputs(out_dir, processed, meta)
    else:
        if name is None:
            raise GraspBenchError("name an object to capture (see 'grasp-bench objects list') "
                                  "or give --real FILE")
        from grasp_bench.objects.catalogue import Catalogue
        from grasp_bench.pictures.sheets import cloud_overlay
        from grasp_bench.sensing.camera import project

        catalogue = Catalogue.load(catalogue_dir)
        entry = catalogue.entry(name)
        result = cap.capture(catalogue, entry.name, cfg, seed)
        processed = result.processed
        pts = processed.points if processed.points is not None else result.raw[:0]
        picture = cloud_overlay(result.cos_incidence, result.mesh_id, project(pts, cfg.camera))
        meta = cap.capture_meta(result, processed, cfg, {"seed": seed})
        cap.write_outputs(out_dir, processed, meta, depth=result.depth, picture=picture)
    counts = ", ".join(f"{k} {v}" for k, v in processed.counts.items())
    if meta.get("settled") is False:
        click.echo(f"warning: {name} had not settled when its drop test's time ran out "
                   "(settled: false in capture.json): the cloud shows it where it was; give "
                   "the scene a longer settle_time or another --seed", err=True)
    if processed.discarded:
        click.echo(f"discarded: {processed.discarded} ({counts}); wrote {out_dir}/capture.json")
        sys.exit(1)
    click.echo(f"wrote {out_dir}: 1024 points{' (topped up)' if processed.filled else ''}; "
               f"{counts}")
