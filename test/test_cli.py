"""The command line (gmd_ros.cli) end to end on tiny models saved as files."""
import numpy as np
import pytest
from tiny_models import tiny_motion_model, tiny_trajectory_model

from gmd_ros.types import Status


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


def test_cli_end_to_end(tmp_path, models):
    import json
    from gmd_ros import cli
    from gmd_ros.models.checkpoint import save_model
    save_model(tmp_path / "m" / "trajectory.safetensors", models[0])
    save_model(tmp_path / "m" / "motion.safetensors", models[1])
    out = tmp_path / "out"
    import os
    map_yaml = os.path.join(os.path.dirname(__file__), "..", "maps", "tb3_sandbox.yaml")  # shipped copy
    rc = cli.main(["--map", map_yaml, "--start", "-0.5", "-0.5", "0", "--goal", "30", "0", "0",
                   "--model-dir", str(tmp_path / "m"), "--steps", "2", "2", "--out", str(out)])
    assert rc == int(Status.GOAL_OUTSIDE_MAP)
    assert json.loads((out / "result.json").read_text())["status_name"] == "GOAL_OUTSIDE_MAP"
    rc = cli.main(["--start", "0", "0", "0", "--goal", "1", "0.5", "0", "--model-dir", str(tmp_path / "m"),
                   "--steps", "2", "2", "--duration", "1.5", "--candidates", "1", "--out", str(out)])
    res = json.loads((out / "result.json").read_text())
    assert rc == res["status"] and res["frames"] == 30 and (out / "motion.npz").exists()
    assert np.loadtxt(out / "root.csv", delimiter=",", skiprows=1).shape == (30, 3)
