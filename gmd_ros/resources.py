"""Data folders shipped with gmd_ros (``maps/``, ``models/``, ``config/``), found the same way from
a source checkout and from an ament install.

A checkout keeps them beside the package (``<checkout>/maps``); ``CMakeLists.txt`` installs them
to ``<prefix>/share/gmd_ros/<name>`` while the package itself goes to
``<prefix>/lib/pythonX.Y/site-packages/gmd_ros``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(name: str, marker: str, package_dir: Optional[Path] = None) -> Path:
    """The folder ``name`` that contains the file ``marker``: the checkout's, else the
    ``share/gmd_ros/<name>`` of the nearest install prefix above the package.  Raises
    ``FileNotFoundError`` (listing the places looked at) when neither has it."""
    pkg = Path(package_dir).resolve() if package_dir is not None else PACKAGE_DIR
    places = [pkg.parent / name] + [prefix / "share" / "gmd_ros" / name for prefix in pkg.parents]
    for place in places:
        if (place / marker).is_file():
            return place
    raise FileNotFoundError(f"no {name}/{marker} beside the package or in an install's share/gmd_ros; "
                            f"looked in: {', '.join(str(p) for p in places)}")


def data_file(name: str, filename: str) -> str:
    """Path of ``<name>/<filename>`` (see :func:`data_dir`) as a string."""
    return str(data_dir(name, filename) / filename)
