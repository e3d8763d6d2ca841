"""The node's parameter rules (gmd_ros.ros.params): every parameter refuses what its rule refuses,
naming itself and the rule, and the ROS descriptors come from the same rules."""
import pytest
from harness import PARAMETERS

pytestmark = pytest.mark.ros


def _all_defaults():
    from gmd_ros.planning.settings import default_config_path, load_settings
    from gmd_ros.ros import params

    template = load_settings(default_config_path())
    table = {**params.NODE_PARAMETERS, **params.planner_parameters(template)}
    return template, table


def test_every_parameter_refuses_what_its_rule_refuses_naming_itself_and_the_rule():
    """Walks every parameter: the defaults pass; every number refuses NaN, +inf and -inf, and a
    value past each end of its range; every string with choices refuses another string; every value
    refuses one of another type. Each refusal names the parameter and the rule."""
    from gmd_ros.ros import params

    template, table = _all_defaults()
    defaults = {n: p.default for n, p in table.items()}
    params.check(dict(defaults), template)
    assert set(table) == PARAMETERS

    def refused(name, value, rule):
        with pytest.raises(params.ParameterError) as err:
            params.check({**defaults, name: value}, template, [name])
        assert f"parameter {name}: " in str(err.value) and rule in str(err.value), (name, value, str(err.value))

    for name, (default, rule) in table.items():
        if isinstance(default, bool):
            refused(name, 1, "not true or false")
        elif isinstance(default, (int, float)):
            refused(name, "1", "is not")
            if isinstance(default, float):
                for bad in (float("nan"), float("inf"), float("-inf")):
                    refused(name, bad, "not a finite number")
            else:
                refused(name, 0.5, "not an integer")
            assert rule.hi is not None, name  # every number has an upper bound
            refused(name, type(default)(rule.hi + 1), "out of range")
            if rule.lo is not None:
                refused(name, type(default)(rule.lo - 1), "out of range")
            else:
                assert rule.above is not None, name
                refused(name, type(default)(rule.above), f"must be > {rule.above:g}")
        elif isinstance(default, str):
            refused(name, 3, "not a string")
            if rule.choices:
                refused(name, "bogus", f"not one of {', '.join(rule.choices)}")
        else:
            refused(name, "odom 0 0 0", "not a list")


def test_the_ros_descriptors_come_from_the_same_rules():
    from gmd_ros.ros import params

    _template, table = _all_defaults()
    for name, param in table.items():
        d = params.descriptor(name, param)
        assert d.description == param.rule.describe() and d.read_only == param.rule.read_only
        ranges = list(d.integer_range) + list(d.floating_point_range)
        if param.rule.lo is not None:
            assert [(r.from_value, r.to_value) for r in ranges] == [(param.rule.lo, param.rule.hi)], name
        else:
            assert not ranges, name
