"""Shipped data folders are found beside a checkout and in an ament install layout."""
from pathlib import Path

import pytest

from gmd_ros import evaluate, resources


def test_checkout_maps_are_found():
    path = Path(evaluate.DEFAULT_MAP)
    assert path.is_file() and path.parent == resources.PACKAGE_DIR.parent / "maps"
    assert evaluate.default_map() == evaluate.DEFAULT_MAP


def test_install_layout_uses_share(tmp_path):
    pkg = tmp_path / "prefix" / "lib" / "python3.11" / "site-packages" / "gmd_ros"
    pkg.mkdir(parents=True)
    share = tmp_path / "prefix" / "share" / "gmd_ros" / "maps"
    share.mkdir(parents=True)
    (share / "tb3_sandbox.yaml").write_text("image: tb3_sandbox.pgm\n")
    assert resources.data_dir("maps", "tb3_sandbox.yaml", package_dir=pkg) == share.resolve()


def test_checkout_wins_over_an_install_above_it(tmp_path):
    pkg = tmp_path / "share" / "gmd_ros" / "src" / "gmd_ros"  # a checkout inside a prefix
    pkg.mkdir(parents=True)
    (pkg.parent / "maps").mkdir()
    (pkg.parent / "maps" / "m.yaml").write_text("x")
    (tmp_path / "share" / "gmd_ros" / "maps").mkdir()
    (tmp_path / "share" / "gmd_ros" / "maps" / "m.yaml").write_text("y")
    assert resources.data_dir("maps", "m.yaml", package_dir=pkg) == (pkg.parent / "maps").resolve()


def test_missing_folder_names_where_it_looked(tmp_path):
    pkg = tmp_path / "lib" / "gmd_ros"
    pkg.mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match=r"no maps/none\.yaml .*looked in: .*share/gmd_ros/maps"):
        resources.data_dir("maps", "none.yaml", package_dir=pkg)
