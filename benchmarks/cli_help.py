"""Wall time of `grasp-bench --help` (target: under 1 s), median of repeated cold starts (20;
``--smoke``: 2)."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def main(repeats: int = 20) -> None:
    exe = shutil.which("grasp-bench") or str(Path(sys.executable).with_name("grasp-bench"))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([exe, "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    print(f"grasp-bench --help: median {statistics.median(times) * 1000:.0f} ms "
          f"over {repeats} runs (max {max(times) * 1000:.0f} ms)")
    print(json.dumps({"benchmark": "cli_help", "cores": os.cpu_count(), "repeats": repeats,
                      "median_s": round(statistics.median(times), 4),
                      "max_s": round(max(times), 4), "target_s": 1.0}))


if __name__ == "__main__":
    main(2 if "--smoke" in sys.argv[1:] else 20)
