"""The package's folders are its architecture: every import points down the layer order.

The order, and which layers may import ROS, are the README's layout table (read from
README.md, so the table and this check cannot drift apart): a module may import its own
layer and the layers listed before it, never one after; a layer whose "imports ROS"
cell is "no" imports no ROS package at all, and one whose cell is "<module> only"
imports ROS in that module only.  Every import counts: module-level and inside
functions, ``import x``, ``from x import y`` (``from sommer_twin import nodes`` too),
relative ones, and ``importlib.import_module`` / ``__import__`` with a constant name; a
dynamic import whose name the check cannot read is allowed only where listed below.
No two modules of the package import each other, directly or around a circle.
"""
import ast
import importlib.metadata
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sommer_twin"

#: modules whose dynamic imports the check cannot read, and what they load
DYNAMIC_IMPORTS = {
    "sommer_twin/ros/topics.py": "message classes named by the interface's ROS types",
}
#: ROS packages by name, for those not installed here (launch files' launch, launch_ros, ...)
ROS_NAME = re.compile(r"(rcl\w*|rmw\w*|rosidl\w*|rosbag2\w*|ros2\w*|rosgraph\w*|launch(_\w+)?|ament_\w+|tf2(_\w+)?"
                      r"|\w+_(msgs|srvs|actions|interfaces)|message_filters|rpyutils|rcutils|rcpputils)")


def _readme_layers() -> list[tuple[str, str]]:
    """(layer, "imports ROS" cell) of every ``sommer_twin/<layer>/`` row of the README's
    layout table, bottom to top."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Layout", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else []
        match = re.fullmatch(r"`sommer_twin/(\w+)/`", cells[0]) if cells else None
        if match:
            rows.append((match.group(1), cells[-1]))
    return rows


LAYER_TABLE = _readme_layers()
#: bottom to top
LAYERS = [name for name, _ in LAYER_TABLE]
ROS_CELL = dict(LAYER_TABLE)


def _ros_allowed(layer: str, module: str) -> bool:
    """May ``module`` (file stem) of ``layer`` import ROS, by the README's table?"""
    cell = ROS_CELL[layer].strip().lower()
    if cell == "yes":
        return True
    if cell == "no":
        return False
    only = re.fullmatch(r"([\w, ]+) only", cell)
    assert only, f"README layout table: unreadable 'imports ROS' cell {ROS_CELL[layer]!r} for {layer}"
    return module in {m.strip() for m in only.group(1).split(",")}


def _ros_distribution_modules() -> set[str]:
    """Top-level modules installed by ROS 2 wheels (distributions named ``ros-*``)."""
    return {module for module, dists in importlib.metadata.packages_distributions().items()
            if any(d.lower().startswith("ros-") for d in dists)}


ROS_INSTALLED = _ros_distribution_modules()


def _is_ros(module: str) -> bool:
    top = module.split(".")[0]
    return top in ROS_INSTALLED or bool(ROS_NAME.fullmatch(top))


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = sorted(PACKAGE.rglob("*.py"))
MODULE_NAMES = {_module_name(p): p for p in MODULES}


def _resolve(path: Path, level: int, module: str | None) -> str:
    """The absolute name of ``from <level dots><module> import ...`` in ``path``."""
    parts = _module_name(path).split(".")
    if path.name != "__init__.py":
        parts = parts[:-1]  # a module's package
    base = parts[:len(parts) - level + 1] if level else []
    return ".".join(base + ([module] if module else []))


def _imports(path: Path, source: str | None = None):
    """(line, imported module) of every import in a module (``source``: its text, if not
    read from ``path``).  ``from m import a`` is ``m.a`` where that is a module of the
    package and ``m`` where ``a`` is a name in ``m`` (both for other packages).  A dynamic
    import whose name is not a constant yields ``(line, None)``."""
    for node in ast.walk(ast.parse(path.read_text() if source is None else source)):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(path, node.level, node.module)
            submodules = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULE_NAMES]
            if target.split(".")[0] != "sommer_twin" or len(submodules) < len(node.names):
                yield node.lineno, target  # names defined in the module itself (or not ours)
            for name in (submodules if target.split(".")[0] == "sommer_twin" else
                         [f"{target}.{a.name}" for a in node.names if a.name != "*"]):
                yield node.lineno, name
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name not in ("import_module", "__import__") or not node.args:
                continue
            arg = node.args[0]
            if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
                yield node.lineno, None
                continue
            dots = len(arg.value) - len(arg.value.lstrip("."))
            yield node.lineno, _resolve(path, dots, arg.value[dots:] or None) if dots else arg.value


def _layer(module: str):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "sommer_twin" else None




def test_the_readme_table_is_read():
    """The parser finds the table (a check that read no layers would pass everything)."""
    assert LAYERS[:3] == ["physics", "simulation", "cosim"] and LAYERS[-1] == "cli"
    assert ROS_CELL["physics"] == "no" and ROS_CELL["nodes"] == "yes"
    assert _ros_allowed("recording", "recorder") and not _ros_allowed("recording", "bag_writer")


def test_every_subpackage_has_a_layer():
    found = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert found <= set(LAYERS), (f"sub-packages without a row in the README's layout table: "
                                  f"{sorted(found - set(LAYERS))}")


@pytest.mark.parametrize("path", MODULES, ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_imports_point_down(path):
    own = path.relative_to(PACKAGE).parts[0] if path.parent != PACKAGE else None
    if own is None or own not in LAYERS:  # sommer_twin/__init__.py; a missing row fails above
        return
    rank = LAYERS.index(own)
    ros_ok = _ros_allowed(own, path.stem)
    where = str(path.relative_to(ROOT))
    upward, ros, dynamic = [], [], []
    for line, target in _imports(path):
        if target is None:
            if where not in DYNAMIC_IMPORTS:
                dynamic.append(f"line {line}")
            continue
        layer = _layer(target)
        if layer in LAYERS and LAYERS.index(layer) > rank:
            upward.append(f"line {line}: {target}")
        if not ros_ok and _is_ros(target):
            ros.append(f"line {line}: {target}")
    assert not upward, f"{own} imports upward: " + "; ".join(upward)
    assert not ros, f"{where} must not import ROS (README layout table): " + "; ".join(ros)
    assert not dynamic, f"{where}: imports whose module name the check cannot read: " + "; ".join(dynamic)


def test_no_import_circles():
    """No module of the package imports itself around a circle (function-level imports included)."""
    graph = {}
    for name, path in MODULE_NAMES.items():
        graph[name] = {t for _, t in _imports(path) if t in MODULE_NAMES and t != name}
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_the_check_sees_every_kind_of_import():
    """Relative, absolute-package, function-level and importlib imports are all seen."""
    targets = {t for _, t in _imports(PACKAGE / "nodes" / "motor_node.py")}
    assert "sommer_twin.cosim.steppers" in targets and "sommer_twin.ros.session" in targets
    assert _layer("sommer_twin.cli.record") == "cli"
    probe = ("from sommer_twin import nodes\n"
             "def f():\n    import importlib\n    importlib.import_module('sommer_twin.tools.launch')\n"
             "    __import__('tf2_ros')\n    importlib.import_module(name)\n"
             "    from .. import viz\n")
    names = [t for _, t in _imports(PACKAGE / "cosim" / "probe.py", probe)]
    assert {"sommer_twin.nodes", "sommer_twin.tools.launch", "tf2_ros", "sommer_twin.viz"} <= set(names)
    assert None in names  # the unreadable one
    assert _is_ros("rclpy.node") and _is_ros("tf2_ros") and _is_ros("launch_ros.actions")
    assert _is_ros("diagnostic_msgs.msg") and not _is_ros("numpy") and not _is_ros("rosbags.typesys")
