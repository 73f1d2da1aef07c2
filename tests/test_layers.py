"""The package's folders are its architecture: every import points down the layer order.

The order is the README's layout table; a module may import its own layer and the
layers listed before it, never one after (the ROS-free core stays ROS-free, and a
newcomer can read the tree from physics up to the command line).
"""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sommer_twin"

#: bottom to top (README, "Layout"); each layer is a sub-package of sommer_twin
LAYERS = ["physics", "simulation", "cosim", "analyses", "sweep", "supervision", "reproduce", "interface", "ros",
          "recording", "calibration", "viz", "nodes", "tools", "cli"]
#: layers that must not import ROS (rclpy or message packages), not even lazily
ROS_FREE = {"physics", "simulation", "cosim", "analyses", "sweep", "supervision", "reproduce", "interface",
            "calibration"}
ROS_MODULES = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs",
               "builtin_interfaces", "rosidl_runtime_py")


def _imports(path: Path):
    """(line, imported module) of every import in a module, relative ones resolved."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
        base_depth = len(parts)
    else:
        base_depth = len(parts) - 1
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[:base_depth - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                names = [f"{target}.{a.name}" for a in node.names] if not node.module else [target]
            else:
                names = [node.module]
            for name in names:
                yield node.lineno, name
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name


def _layer(module: str):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "sommer_twin" else None


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def test_every_subpackage_has_a_layer():
    found = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert found <= set(LAYERS), f"sub-packages without a place in the layer order: {found - set(LAYERS)}"


@pytest.mark.parametrize("path", MODULES, ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_imports_point_down(path):
    own = path.relative_to(PACKAGE).parts[0] if path.parent != PACKAGE else None
    if own is None:  # sommer_twin/__init__.py
        return
    rank = LAYERS.index(own)
    upward, ros = [], []
    for line, target in _imports(path):
        layer = _layer(target)
        if layer in LAYERS and LAYERS.index(layer) > rank:
            upward.append(f"line {line}: {target}")
        if own in ROS_FREE and target.split(".")[0] in ROS_MODULES:
            ros.append(f"line {line}: {target}")
    assert not upward, f"{own} imports upward: " + "; ".join(upward)
    assert not ros, f"{own} must not import ROS: " + "; ".join(ros)


def test_the_check_sees_relative_imports():
    """The parser resolves ``from ..x import y`` (a check that found nothing would pass)."""
    targets = {t for _, t in _imports(PACKAGE / "nodes" / "motor_node.py")}
    assert "sommer_twin.cosim.steppers" in targets and "sommer_twin.ros.session" in targets
    assert _layer("sommer_twin.cli.record") == "cli"
