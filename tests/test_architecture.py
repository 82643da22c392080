"""The two sides apart: the robot side (``hintik.robot``) imports nothing of the simulator,
and the modules' old top-level names still load, with a deprecation warning."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "hintik"

#: what the robot side may load of hintik: itself and the package's shared basics
ROBOT_MAY_LOAD = ("hintik", "hintik.errors", "hintik._moved", "hintik._chunks", "hintik._rows",
                  "hintik.catalog")

# a robot's program: the controller on a scan of its own sensor, no simulator in sight
_ROBOT_PROGRAM = """
import json, sys
import torch
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.controllers import CONTROLLERS, make_controller
from hintik.robot.online import OnlineIK, measured_scan

arm = Arm("planar3")
cfg = RunConfig(max_steps=20)
ik = OnlineIK(arm, cfg)
th0 = torch.tensor([[2.88, -2.67, -0.19]], dtype=torch.float64)
sensor = cfg.sensor.for_arm(True)

def scan(o, R):  # a sensor that sees a wall 0.4 m away in every direction
    ranges = torch.full((o.shape[0], sensor.gamma_y.numel(), sensor.gamma_z.numel()), 0.4,
                        dtype=torch.float64)
    return measured_scan(sensor, ranges, o, R)

ik.reset(th0, 0.3, scan(*ik.sensor_pose(th0)))
for _ in range(5):
    wanted = ik.scan_wanted()
    rows = torch.nonzero(wanted).squeeze(1)
    ik.step(scan(*ik.sensor_pose(rows=rows)) if bool(wanted.any()) else None)
names = list(CONTROLLERS)
for name in names:
    if name != "distance":
        make_controller(name)
robot = sorted(m for m in sys.modules if m.startswith("hintik"))
sweeps = any(m.split(".")[0] in ("pyarrow", "ray", "plotly") for m in sys.modules)
import hintik
hintik.simulate  # the simulator, for the check that the listing sees it
after = sorted(m for m in sys.modules if m.startswith("hintik"))
print(json.dumps({"robot": robot, "after": after, "controllers": names,
                  "sweep_libraries": sweeps}))
"""


def _run(program: str) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(program)], capture_output=True,
                         text=True, check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _allowed(name: str) -> bool:
    return name in ROBOT_MAY_LOAD or name == "hintik.robot" or name.startswith("hintik.robot.")


def test_the_robot_side_runs_without_loading_the_simulator():
    got = _run(_ROBOT_PROGRAM)
    assert [m for m in got["robot"] if not _allowed(m)] == []
    assert "hintik.robot.online" in got["robot"] and "hintik.robot.network" in got["robot"]
    assert not got["sweep_libraries"]  # (matplotlib comes with pytorch-kinematics)
    # the registry lists the simulator's map-aware controller without importing it ...
    assert "distance" in got["controllers"] and "hint-nn" in got["controllers"]
    # ... and the same listing does see the simulator once it is loaded
    assert "hintik.sim.loop" in got["after"] and not _allowed("hintik.sim.loop")


def _hintik_imports(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found += [(node.lineno, node.module)] + [
                (node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return [(n, m) for n, m in found if m == "hintik" or m.startswith("hintik.")]


def test_no_robot_module_imports_the_simulator_anywhere_in_its_source():
    # function-local imports and those under TYPE_CHECKING count too
    bad = []
    for p in sorted((PKG / "robot").rglob("*.py")):
        for line, mod in _hintik_imports(p):
            top = mod.split(".")[1] if "." in mod else ""
            if mod != "hintik" and top not in ("robot", *(m.split(".")[1] for m in
                                                          ROBOT_MAY_LOAD[1:])):
                bad.append(f"{p.relative_to(PKG.parent)}:{line} imports {mod}")
    assert bad == []


def test_the_source_check_finds_a_simulator_import(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("def f():\n    from hintik.sim.world import World\n")
    assert (2, "hintik.sim.world") in _hintik_imports(p)


_OLD_NAMES = """
import json, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    from hintik.online import OnlineIK
    import hintik.space
    from hintik.spaces.pipe import Pipe
    from hintik.controllers.distance import Distance
    import hintik.random_tubes
import hintik.robot.online, hintik.sim.spaces.tube, hintik.sim.spaces.pipe, hintik.sim.distance
import hintik.sim.spaces.random_tube
print(json.dumps({
    "same": [OnlineIK is hintik.robot.online.OnlineIK, hintik.space is hintik.sim.spaces.tube,
             Pipe is hintik.sim.spaces.pipe.Pipe, Distance is hintik.sim.distance.Distance,
             hintik.random_tubes is hintik.sim.spaces.random_tube],
    "spec": hintik.sim.spaces.tube.__spec__.name,
    "warned": sorted({str(w.message).split()[0] for w in caught
                      if issubclass(w.category, DeprecationWarning)
                      and str(w.message).startswith("hintik.")})}))
"""


def test_old_import_paths_give_the_moved_modules_with_a_warning():
    got = _run(_OLD_NAMES)
    assert got["same"] == [True] * 5
    assert got["spec"] == "hintik.sim.spaces.tube"  # the module keeps its own spec
    assert {"hintik.online", "hintik.space", "hintik.spaces", "hintik.controllers",
            "hintik.random_tubes"} <= set(got["warned"])


def test_the_simulator_never_writes_the_robot_sides_state(monkeypatch):
    """Every write of a :class:`RobotState` field over rollouts that end ``collided``
    (found by the simulator after the fact), ``blocked`` and ``max_steps`` comes from
    the robot side's own code."""
    import numpy as np

    import hintik
    from hintik.robot.arm import Arm
    from hintik.robot.config import RunConfig
    from hintik.robot.online import RobotState
    from hintik.sim.loop import simulate

    writers: set[str] = set()
    plain = object.__setattr__

    def spy(self, name, value):
        writers.add(sys._getframe(1).f_globals["__name__"])
        plain(self, name, value)

    monkeypatch.setattr(RobotState, "__setattr__", spy)
    arm = Arm("planar3")
    # a 60 deg bend in a 0.6 m tube: pinv, unguarded, cuts the corner
    bend = hintik.tube([[1.01, 0.484], [1.61, 0.484], [2.11, 1.350]], 0.6)
    start = np.radians([165.0, -153.0, -11.0])
    ends = set()
    for cfg in (RunConfig(controller="pinv", guard=False, max_steps=300).without_safety(),
                RunConfig(max_steps=40)):
        r = simulate(arm, bend, start, cfg)
        ends.add(r.status[0])
    assert ends == {"collided", "max_steps"}
    assert writers and all(w.startswith("hintik.robot.") for w in writers), writers
