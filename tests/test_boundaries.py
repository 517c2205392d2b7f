"""The architecture's seams, checked from the source: no import cycle in the server, and a
client that reaches the server only through the wire and the shared module set."""

from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import numpy as np
import pytest

from catchsim_server import SHARED_MODULES
from catchsim_server.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SERVER = ROOT / "catchsim_server"
CLIENT = ROOT / "clients" / "matlab_like" / "catchsim_client"


def _module_name(path: Path, top: Path, package: str) -> str:
    parts = list(path.relative_to(top).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([package, *parts])


def _imports(path: Path, module: str) -> set[str]:
    """Every module ``path`` imports, at any depth (lazy and TYPE_CHECKING imports too)."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def _graph(top: Path, package: str) -> dict[str, set[str]]:
    modules = {_module_name(p, top, package): p for p in top.rglob("*.py")}
    return {m: _imports(p, m) & modules.keys() - {m} for m, p in modules.items()}


def test_the_server_package_has_no_import_cycle() -> None:
    """Counting every import, even under TYPE_CHECKING or inside a function: a cycle there
    is a design knot (two modules that each need the other) even when Python tolerates it."""
    graph = _graph(SERVER, "catchsim_server")
    assert len(graph) > 20
    try:
        tuple(TopologicalSorter(graph).static_order())
    except CycleError as exc:
        pytest.fail(f"import cycle: {' -> '.join(exc.args[1])}")


def test_the_client_imports_only_the_shared_modules_of_the_server() -> None:
    graph_modules = {_module_name(p, CLIENT, "catchsim_client"): p for p in CLIENT.rglob("*.py")}
    reached = {
        (module, name)
        for module, path in graph_modules.items()
        for name in _imports(path, module)
        if name.split(".")[0] == "catchsim_server"
    }
    allowed = set(SHARED_MODULES) | {"catchsim_server"}
    outside = sorted(
        (m, n) for m, n in reached if n not in allowed and n.rsplit(".", 1)[0] not in SHARED_MODULES
    )
    assert not outside, f"client modules import server internals: {outside}"
    assert reached, "the client uses the shared modules (thrower, scene), so some must show"


def test_the_client_and_the_shared_modules_import_without_pybullet() -> None:
    """With ``pybullet`` made unimportable, every shared module and every client module still
    imports: the client needs no physics engine (its embedded server is a subprocess)."""
    client = sorted(
        _module_name(p, CLIENT, "catchsim_client")
        for p in CLIENT.rglob("*.py")
        if p.name != "__main__.py"
    )
    code = (
        "import importlib, sys\n"
        "sys.modules['pybullet'] = None\n"
        "sys.modules['pybullet_data'] = None\n"
        f"for name in {list(SHARED_MODULES) + client!r}:\n"
        "    importlib.import_module(name)\n"
        "assert 'pybullet' not in {m for m, v in sys.modules.items() if v is not None}\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


def test_the_3r_urdf_and_the_kinematic_arm_agree() -> None:
    """The dissertation's arm exists twice, as the URDF the catch_3r server loads and as the
    closed-form model the kinematic studies use: lengths, limits, speeds and base must match,
    and so must the end-effector position the server computes for the same joint angles."""
    from catchsim_client.control.arm3r import Arm3R
    from catchsim_server.world import World

    arm = Arm3R()
    scene = load_scene("catch_3r")
    urdf = ET.parse(ROOT / "scenes" / "urdf" / "arm3r.urdf").getroot()
    joints = {j.get("name"): j for j in urdf.iter("joint")}

    def origin(name: str) -> np.ndarray:
        return np.array([float(v) for v in joints[name].find("origin").get("xyz").split()])

    np.testing.assert_allclose(origin("q2"), [0, 0, arm.l1], atol=1e-12)
    np.testing.assert_allclose(origin("q3"), [arm.l2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(origin("ee_joint"), [arm.l3, 0, 0], atol=1e-12)
    for k, name in enumerate(("q1", "q2", "q3")):
        limit = joints[name].find("limit")
        assert float(limit.get("lower")) == pytest.approx(arm.q_min[k], abs=1e-9)
        assert float(limit.get("upper")) == pytest.approx(arm.q_max[k], abs=1e-9)
        assert float(limit.get("velocity")) == arm.qdot_max[k]
        assert scene.robot.joints[k].max_velocity == arm.qdot_max[k]
    np.testing.assert_allclose(scene.robot.base_position, arm.base, atol=1e-12)

    world = World(scene)
    try:
        rng = np.random.default_rng(0)
        for q in rng.uniform(arm.q_min, arm.q_max, size=(20, 3)):
            world.reset_joints(q)
            np.testing.assert_allclose(world.catch_point(), arm.forward(q), atol=1e-9)
    finally:
        world.close()
