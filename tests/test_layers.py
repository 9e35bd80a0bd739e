"""The layers the folders show, enforced: pure models and theory (numpy, scipy) <- the
graph's interface <- rclpy nodes <- runner and tools. docs/architecture.md draws them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from graph_support import ROOT

PACKAGES = ("fad_core", "fad_msgs_py", "fad_ros", "fad_human_model", "fad_plant_sim",
            "fad_control", "fad_analysis", "fad_runner")
MODEL_PACKAGES = ("fad_human_model", "fad_plant_sim", "fad_control")
# Third-party roots a pure module must never reach, even through another fad module.
ROS_ROOTS = ("rclpy", "rosidl_runtime_py", "rosbags", "mcap", "builtin_interfaces",
             "geometry_msgs", "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs",
             "rcl_interfaces", "std_msgs")
PURE_INTERFACE = ("fad_msgs_py.names", "fad_msgs_py.params", "fad_msgs_py.safe_yaml",
                  "fad_msgs_py.scenarios")


def modules() -> dict[str, Path]:
    found = {"launch_fad": ROOT / "launch_fad.py"}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(path: Path) -> set[str]:
    """Every module `path` imports, at any depth of its code (a function's import too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def layer(module: str) -> str:
    if module.startswith("fad_core"):
        return "core"
    if module in PURE_INTERFACE:
        return "pure interface"
    if module.startswith("fad_msgs_py"):
        return "interface"
    if module.startswith(MODEL_PACKAGES):
        # a model package's rclpy side: its node, and modules named node_* beside it
        last = module.rsplit(".", 1)[-1]
        return "node" if last == "node" or last.startswith("node_") else "model"
    if module.startswith("fad_analysis.theory"):
        return "theory"
    if module.startswith("fad_analysis.bag"):
        return "bag"
    if module.startswith("fad_analysis.operator"):
        return "operator"  # identification: offline, and live in the analysis node
    if module.startswith(("fad_ros", "fad_analysis.ros")):
        return "node"
    return "tool"  # the runner, the CLI, the figures, the package fronts


# What each layer may import of fad (by layer), and whether it must stay free of ROS.
ALLOWED = {
    "core": ({"core"}, True),
    "pure interface": ({"core", "pure interface"}, True),
    "interface": ({"core", "pure interface", "interface"}, False),
    "model": ({"core", "pure interface", "model"}, True),
    "theory": ({"core", "pure interface", "model", "theory"}, True),
    "bag": ({"core", "pure interface", "interface", "theory", "bag"}, False),
    "operator": ({"core", "pure interface", "interface", "model", "theory", "bag",
                  "operator"}, False),  # reads bags (report.bag_series)
    "node": ({"core", "pure interface", "interface", "model", "theory", "bag", "operator",
              "node"}, False),
}


def fad_imports(found: dict[str, Path]) -> dict[str, set[str]]:
    """Per module, the fad modules it imports (a `from package import module` counts as
    the module)."""
    graph = {}
    for module, path in found.items():
        graph[module] = {name for name in imports(path) if name in found}
    return graph


def test_each_layer_imports_only_the_layers_below_it():
    found = modules()
    broken = []
    for module, targets in fad_imports(found).items():
        allowed, _ = ALLOWED.get(layer(module), (None, False))
        if allowed is None:
            continue
        for target in targets:
            if layer(target) not in allowed and not target.startswith(module):
                broken.append(f"{module} ({layer(module)}) imports {target} ({layer(target)})")
    assert not broken, "\n".join(broken)


def test_a_model_package_never_imports_another():
    broken = [f"{m} imports {t}" for m, targets in fad_imports(modules()).items()
              for t in targets if layer(m) == "model" and layer(t) == "model"
              and t.split(".")[0] != m.split(".")[0]]
    assert not broken, "\n".join(broken)


def test_pure_modules_never_reach_ros_even_through_another_module():
    found = modules()
    graph = fad_imports(found)
    third_party = {m: {n.split(".")[0] for n in imports(p)} for m, p in found.items()}
    broken = []
    for module in found:
        if not ALLOWED.get(layer(module), (None, False))[1]:
            continue
        seen, todo = set(), [module]
        while todo:
            current = todo.pop()
            if current in seen:
                continue
            seen.add(current)
            todo.extend(graph[current])
            hit = third_party[current] & set(ROS_ROOTS)
            if hit:
                broken.append(f"{module} reaches {sorted(hit)} through {current}")
    assert not broken, "\n".join(broken)


def test_importing_every_pure_module_loads_no_ros_module():
    """The same rule checked a second way: by what an interpreter actually loads."""
    pure = [m for m in modules() if ALLOWED.get(layer(m), (None, False))[1]]
    code = ("import importlib, sys\n"
            f"for m in {pure!r}: importlib.import_module(m)\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_ROOTS!r}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]", result.stdout
    assert len(pure) > 20  # the rule covers the models, the core and the theory
