"""Usage: loop_declutter.py [POLICY] [ROUNDS] [WORKERS] [KILL_AFTER_S]. A declutter run of
POLICY (default: the rule, `heuristic`), ROUNDS rounds of 5 objects on pile scenes, seed 0,
on WORKERS local processes (target: 100 rounds within 15 minutes on 2 cores), three times
through the command line as a user runs it:

1. from nothing, timed;
2. again from nothing: the JSON must be byte-identical;
3. from nothing, killed with SIGKILL after KILL_AFTER_S seconds (default 40 % of run 1),
   then the same command again: it resumes from the rounds stored in OUT.work/ and must
   write the same bytes.

``--smoke``: 1 round of 2 objects on 1 worker (unless ROUNDS and WORKERS are given) through the
same three runs, in about 15 s (each run starts the command line afresh). Last line: one JSON
object."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(args: list[str], out: Path, kill_after: float | None = None) -> float:
    t0 = time.perf_counter()
    # A session of its own, so that SIGKILL takes its worker processes too.
    proc = subprocess.Popen([*args, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(timeout=kill_after)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return -1.0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed with exit code {proc.returncode}")
    return time.perf_counter() - t0


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(policy: str = "heuristic", rounds: int = 100, workers: int = 2,
         kill_after: float | None = None, objects: int = 5) -> None:
    exe = Path(sys.executable).with_name("grasp-bench")
    args = [str(exe), "declutter", policy, "--scenes", "pile", "--rounds", str(rounds),
            "--objects", str(objects), "--seeds", "0", "--workers", str(workers)]
    with tempfile.TemporaryDirectory() as tmp:
        a, b, c = (Path(tmp) / n for n in ("first.json", "second.json", "resumed.json"))
        wall = _run(args, a)
        wall2 = _run(args, b)
        kill = kill_after if kill_after is not None else 0.4 * wall
        stored_before = 0
        if _run(args, c, kill_after=kill) < 0:
            stored_before = len(list((Path(tmp) / "resumed.json.work" / "jobs").glob("*.npz")))
            resumed = _run(args, c)
        else:
            resumed = 0.0
        result = json.loads(a.read_text())
        print(f"{policy}: {rounds} rounds in {wall:.1f} s on {workers} workers; grasp success "
              f"{100 * result['grasp_success']['rate']:.1f} %, declutter rate "
              f"{100 * result['declutter_rate']['rate']:.1f} %")
        print(json.dumps({
            "cores": os.cpu_count(), "workers": workers, "policy": policy,
            "rounds": rounds, "objects": objects, "wall_s": round(wall, 1),
            "wall_min": round(wall / 60, 2), "second_run_s": round(wall2, 1),
            "seconds_per_round_per_worker": round(wall * workers / rounds, 2),
            "identical_rerun": _sha(a) == _sha(b),
            "killed_after_s": round(kill, 1), "rounds_stored_when_killed": stored_before,
            "resume_s": round(resumed, 1), "identical_after_resume": _sha(a) == _sha(c),
            "grasp_success": result["grasp_success"]["rate"],
            "declutter_rate": result["declutter_rate"]["rate"],
            "sha256": _sha(a)}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    main(a[0] if a else "heuristic", int(a[1]) if len(a) > 1 else 1 if smoke else 100,
         int(a[2]) if len(a) > 2 else 1 if smoke else 2, float(a[3]) if len(a) > 3 else None,
         2 if smoke else 5)
