"""Where the data that the commands need by default lies: the catalogue (``object_meshes/``)
and the split definitions (``splits/``).

A source checkout (or an editable install) has them at the repository root, beside the
package. A wheel carries copies inside the package, under ``grasp_bench/_shipped/`` (setup.py
copies them at build time: 4.8 MB, the catalogue's manifest with every file's sha256), so an
installed package needs no checkout, no network and no first-use download: the same bytes the
repository holds, which ``objects verify`` checks against the manifest.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent

#: The folders a wheel ships (setup.py reads this list).
SHIPPED = ("object_meshes", "splits")


def resource_dir(name: str) -> Path:
    """The folder ``name`` (one of SHIPPED): the checkout's when the package runs from one,
    else the copy inside the installed package."""
    checkout = _PACKAGE.parent / name
    if checkout.is_dir():
        return checkout
    return _PACKAGE / "_shipped" / name
