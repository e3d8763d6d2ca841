"""The planner settings (gmd_ros.planning.settings): config/planner.yaml documents the defaults,
dotted updates, and the rules every setting is checked by."""
import re
from dataclasses import replace

import pytest
from harness import TOP
from tiny_models import fast

from gmd_ros.planner import Planner, PlannerSettings, load_settings
from gmd_ros.planning.settings import flatten, settings_from_dict
from gmd_ros.types import PlanningError, Status


def test_heading_tolerance_is_validated():
    with pytest.raises(ValueError, match="heading_tolerance_deg"):
        fast(selection__heading_tolerance_deg=-1.0)


def test_settings_yaml_and_from_default(tmp_path):
    import os
    cfg = os.path.join(TOP, "config", "planner.yaml")
    s = load_settings(cfg)
    assert s == PlannerSettings()  # the file documents the defaults
    assert s.stage1.steps == 20 and s.imputation.tau == 100
    assert load_settings(cfg, stage1={"steps": 3}).stage1 == replace(s.stage1, steps=3)
    assert s.updated({"stage2.guidance.scale": 5.0}).stage2.guidance.scale == 5.0
    assert s.updated({"stage2.guidance.scale": 5.0}).stage1 == s.stage1
    with pytest.raises(ValueError, match="'no_such_key'"):
        load_settings(None, no_such_key=1)
    with pytest.raises(ValueError, match="'stage1.stepz'"):
        load_settings(None, stage1={"stepz": 1})
    with pytest.raises(ValueError, match="'steps_stage1'"):  # the flat names of before are unknown
        s.updated({"steps_stage1": 4})
    with pytest.raises(ValueError, match="limits.long_goals"):
        s.updated({"limits.long_goals": "teleport"})
    for name, bad, rule in [("stage1.steps", 0, "out of range [1, 10000]"), ("stage1.steps", 2.5, "not an integer"),
                            ("stage2.guidance.scale", float("nan"), "not a finite number"),
                            ("limits.max_duration", 0.0, "must be > 0"), ("ablation.two_stage", 1, "true or false"),
                            ("selection.heading_tolerance_deg", 181.0, "out of range [0, 180]")]:
        with pytest.raises(ValueError, match=rf"{name}: .*{re.escape(rule)}"):
            s.updated({name: bad})
    for gone in ("stage1.spacing", "stage1.route_steps", "imputation.heading", "post.foot_cleanup_method"):
        with pytest.raises(ValueError, match="unknown planner setting"):
            s.updated({gone: None})
    flat = flatten(s)
    assert flat["stage1.guidance.scale"] == 100.0 and flat["post.foot_cleanup"] is True
    assert isinstance(load_settings(None, stage2={"guidance": {"scale": 50}}).stage2.guidance.scale, float)
    assert settings_from_dict(flat) == s
    with pytest.raises(PlanningError) as e:
        Planner.from_default(model_dir=str(tmp_path))
    assert e.value.status == Status.MODEL_ERROR


def test_stage2_spacing_is_dense_at_high_noise_by_default_and_even_on_request():
    from gmd_ros.planning.settings import fixed_steps
    s = PlannerSettings()
    assert s.stage2.spacing == "rquad" and s.stage2.timesteps(1000) == [0, 555, 888, 999]
    even = s.updated({"stage2.spacing": "even"})
    assert even.stage2.timesteps(1000) == [0, 333, 666, 999]
    assert s.updated(fixed_steps(10, 5)).stage2.timesteps(1000) == [0, 250, 500, 749, 999]
    assert s.updated({"stage2.steps": 1}).stage2.timesteps(1000) == [999]
    with pytest.raises(ValueError, match="stage2.spacing.*not one of rquad, even"):
        s.updated({"stage2.spacing": "quadratic"})
