"""The package's shape: the layering of its imports (no package cycle), the planner without the
data generator, docs/ARCHITECTURE.md listing every module and the ones that import ROS, and the
tests' layout that mirrors the package (test/README.md)."""
import ast
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PKG = ROOT / "gmd_ros"

# Lower layers never import higher ones (docs/ARCHITECTURE.md, "Layers").
LAYERS = (
    ("gmd_ros.types", "gmd_ros.frames", "gmd_ros.text_checks", "gmd_ros.cow"),
    ("gmd_ros.maps", "gmd_ros.route", "gmd_ros.motion"),
    ("gmd_ros.goals", "gmd_ros.plan_checks", "gmd_ros.diffusion"),
    ("gmd_ros.models",),
    ("gmd_ros.planning", "gmd_ros.train"),
    ("gmd_ros.planner", "gmd_ros.data"),
    ("gmd_ros.evaluate", "gmd_ros.robots", "gmd_ros.cli"),
    ("gmd_ros.ros",),
)


def _modules() -> dict:
    out = {}
    for f in sorted(PKG.rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


MODULES = _modules()


def _imports(name: str, path: pathlib.Path) -> set:
    """Every gmd_ros module ``name`` imports, at the top or inside a function."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1]) if node.level else ""
            mod = ".".join(p for p in (base, node.module or "") if p)
            for alias in node.names:
                full = f"{mod}.{alias.name}"
                found.add(full if full in MODULES else mod)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    # gmd_ros.msg, .srv and .action are the generated ROS interfaces, not modules of this package
    return {m for m in found if _unit(m) in UNITS and m != name}


def _unit(module: str) -> str:
    """The package a module belongs to (a top-level module is its own unit)."""
    return ".".join(module.split(".")[:2])


UNITS = {_unit(m) for m in MODULES if m != "gmd_ros"}


def _layer(module: str) -> int:
    unit = _unit(module)
    for k, layer in enumerate(LAYERS):
        if unit in layer:
            return k
    raise AssertionError(f"{module} is in no layer of LAYERS")


GRAPH = {m: _imports(m, p) for m, p in MODULES.items() if m != "gmd_ros"}


def test_every_module_imports_only_its_own_layer_or_lower_ones():
    wrong = sorted(f"{m} -> {t}" for m, targets in GRAPH.items() for t in targets if _layer(t) > _layer(m))
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


def test_motion_imports_no_model_sampler_or_planner_code():
    for m, targets in GRAPH.items():
        if m.startswith("gmd_ros.motion."):
            bad = {t for t in targets if _unit(t) in ("gmd_ros.models", "gmd_ros.diffusion", "gmd_ros.planning",
                                                      "gmd_ros.data", "gmd_ros.ros", "gmd_ros.robots")}
            assert not bad, f"{m} imports {sorted(bad)}"


def test_the_package_graph_has_no_cycle():
    units = {}
    for m, targets in GRAPH.items():
        units.setdefault(_unit(m), set()).update(_unit(t) for t in targets if _unit(t) != _unit(m))
    state, path = {}, []

    def visit(u):
        state[u] = "open"
        path.append(u)
        for v in sorted(units.get(u, ())):
            if state.get(v) == "open":
                raise AssertionError("package cycle: " + " -> ".join(path[path.index(v):] + [v]))
            if v not in state:
                visit(v)
        path.pop()
        state[u] = "done"

    for u in sorted(units):
        if u not in state:
            visit(u)


def test_importing_the_planner_and_the_node_leaves_the_data_generator_out():
    code = ("import sys, gmd_ros.planner, gmd_ros.ros.node; "
            "print(sorted(m for m in sys.modules if m.startswith('gmd_ros.data')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


ARCH = (ROOT / "docs" / "ARCHITECTURE.md").read_text()


@pytest.mark.parametrize("module", sorted(m for m, p in MODULES.items() if p.name != "__init__.py"))
def test_architecture_md_lists_the_module(module):
    rel = str(MODULES[module].relative_to(PKG))
    assert f"`{rel}`" in ARCH, f"docs/ARCHITECTURE.md does not list `{rel}`"


def test_architecture_md_names_exactly_the_modules_that_import_ros():
    ros = re.compile(r"^\s*(from|import)\s+(rclpy|launch\w*|ament_\w+|\w+_msgs|\w+_interfaces|gmd_ros\.(msg|srv|action))\b",
                     re.M)
    actual = sorted(str(p.relative_to(PKG)) for p in MODULES.values() if ros.search(p.read_text()))
    section = ARCH.split("## The ROS boundary", 1)[1].split("\n## ", 1)[0]
    listed = sorted(set(re.findall(r"`([\w/]+\.py)`", section)))
    assert listed == actual


def test_the_readme_stays_a_usage_page_within_12_kb():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.encode()) <= 12_000
    assert not re.search(r"\bissue #?\d+", text, re.I)  # history lives in git, not in the docs


# ---------------------------------------------------------------------------------------- the tests' layout
TESTS = ROOT / "test"
HELPERS = ("conftest.py", "harness.py", "tiny_models.py")  # in test/: the shared helpers, no tests
FOLDERS = {"dataset": "data"}  # test/dataset/ tests gmd_ros/data/ (test/data/ holds the fixture data)


def _tested_module(rel: pathlib.PurePath):
    """The gmd_ros module the test file ``rel`` (relative to test/) is named after, or None:
    <package>/test_<module>.py and <package>/test_<module>_<concern>.py name gmd_ros/<package>/<module>.py
    (the longest module name that exists), test_<module>[_<concern>].py at the top gmd_ros/<module>.py."""
    if len(rel.parts) > 2 or not rel.name.startswith("test_") or rel.suffix != ".py":
        return None
    package = PKG / FOLDERS.get(rel.parts[0], rel.parts[0]) if len(rel.parts) == 2 else PKG
    words = rel.stem[len("test_"):].split("_")
    for k in range(len(words), 0, -1):
        module = package / ("_".join(words[:k]) + ".py")
        if module.name != "__init__.py" and module.is_file():
            return module
    return None


def test_every_test_file_is_a_system_test_or_named_after_the_module_it_tests():
    """test/README.md's rule, on every .py file under test/ but the fixture data (test/data/): a
    shared helper, a test of the whole product in system/, or a test file named after an existing
    module at the mirrored path; and no two test files of one name (pytest imports them by name)."""
    P = pathlib.PurePath
    assert _tested_module(P("motion/test_body.py")) == PKG / "motion" / "body.py"
    assert _tested_module(P("ros/test_node_replan.py")) == PKG / "ros" / "node.py"
    assert _tested_module(P("dataset/test_synth.py")) == PKG / "data" / "synth.py"
    assert _tested_module(P("test_text_checks_prompts.py")) == PKG / "text_checks.py"
    for off in ("test_gates.py", "ros/test_planner.py", "test_node.py", "motion/test_motion_body.py", "ros/node_test.py",
                "planning/test___init__.py", "ros/deep/test_node.py"):
        assert _tested_module(P(off)) is None, off
    files = sorted(p.relative_to(TESTS) for p in TESTS.rglob("*.py") if p.relative_to(TESTS).parts[0] != "data")
    wrong = [str(rel) for rel in files
             if not (len(rel.parts) == 1 and rel.name in HELPERS)
             and not (len(rel.parts) == 2 and rel.parts[0] == "system" and rel.name.startswith("test_"))
             and _tested_module(rel) is None]
    assert not wrong, "test files outside the rule of test/README.md:\n" + "\n".join(wrong)
    names = [rel.name for rel in files]
    assert len(names) == len(set(names)), sorted({n for n in names if names.count(n) > 1})
