"""MkDocs hook: pages kept beside the code they describe (the leaderboard, the catalogue's
README, the changelog) join the site as they are, so that they are written once."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]

#: (source relative to the repository root, path in the site's docs tree)
OUTSIDE = [
    ("leaderboard/LEADERBOARD.md", "leaderboard/LEADERBOARD.md"),
    ("leaderboard/index.html", "leaderboard/index.html"),
    ("object_meshes/README.md", "catalogue/README.md"),
    ("CHANGELOG.md", "changelog.md"),
]


def on_files(files: Files, config: Any) -> Files:
    """Add the outside pages, and the leaderboard entries their rows link to."""
    pairs = list(OUTSIDE)
    pairs += [(p.relative_to(ROOT).as_posix(), p.relative_to(ROOT).as_posix())
              for p in sorted((ROOT / "leaderboard" / "entries").glob("*.json"))]
    for source, dest in pairs:
        files.append(File.generated(config, dest, abs_src_path=str(ROOT / source)))
    return files
