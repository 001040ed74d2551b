"""The elbow the Moco benchmark gives OpenSim is brachium's reach model, state by state.

``benchmarks/ocp.py`` maps the reach's model (the physiological preset: no passive fibre force,
a joint spring of 0.5 N m/rad about 107° and a viscosity of 0.5 N m s/rad, activation dynamics)
onto an OpenSim model (``benchmarks/moco_reach.py``: ``DeGrooteFregly2016Muscle`` with
``ignore_passive_fiber_force`` and a ``SpringGeneralizedForce``). Here both models' state
derivatives are compared at the same states and excitations; OpenSim runs in a subprocess
(``moco_reach.py --rates``). The same check with a fibre damping of 0.01 compares brachium's
``MuscleTendonUnit.damping`` with OpenSim's ``fiber_damping``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brachium import tasks
from brachium.models.elbow import elbow
from brachium.models.passive import PASSIVE_PRESETS
from validation.opensim_support import opensim_available

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"

pytestmark = pytest.mark.skipif(not opensim_available(),
                                reason="opensim not importable in a subprocess")


def _benchmark():
    """benchmarks/ocp.py as a module (it imports benchmark_common from its own folder)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location("benchmark_ocp", BENCHMARKS / "ocp.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: the physiological preset with OpenSim's former default fibre damping (0.01) added
FIBRE_DAMPED = dataclasses.replace(PASSIVE_PRESETS["physiological"], name="fibre-damped",
                                   fibre_damping=0.01)


@pytest.mark.parametrize("preset", ["physiological", FIBRE_DAMPED], ids=["benchmark", "damped"])
def test_moco_model_has_brachiums_state_derivatives(tmp_path, preset):
    bench = _benchmark()
    if preset == "physiological":  # the benchmark's own reach
        task = tasks.reach(**bench.MOCO_TASK)
        assert task.model.options["passive"] == "physiological"
    else:
        model = elbow(curves="degroote2016", activation_dynamics=True, passive=preset)
        task = tasks.reach(model, **bench.MOCO_TASK)
    cfg = bench.moco_parameters([], task, preset)
    model = task.model
    assert cfg["passive"] == {"fibre_passive": False, "stiffness": 0.5,
                              "rest_angle": pytest.approx(math.radians(107.0)), "damping": 0.5,
                              "fibre_damping": 0.0 if preset == "physiological" else 0.01}
    names = [m["name"] for m in cfg["muscles"]]
    rng = np.random.default_rng(3)
    n = 16
    points = np.column_stack([rng.uniform(0.1, 2.3, n), rng.uniform(-8.0, 8.0, n),
                              rng.uniform(0.0, 1.0, (n, 2)), rng.uniform(0.0, 1.0, (n, 2))])
    # the reach's start, held at rest with its equilibrium activations (steady excitations)
    a0 = [task.initial_state[f"a_{name}"] for name in names]
    start = [task.initial_state["theta_elbow"], 0.0, *a0, *a0]
    # silent muscles: only the joint spring and damper act (the passive torque of the preset)
    silent = [[math.radians(deg), w, 0.0, 0.0, 0.0, 0.0]
              for deg, w in ((30.0, 0.0), (107.0, 2.0), (130.0, -3.0))]
    points = np.vstack([start, silent, points])
    (tmp_path / "params.json").write_text(json.dumps(cfg))
    (tmp_path / "points.json").write_text(json.dumps(points.tolist()))
    r = subprocess.run([sys.executable, str(BENCHMARKS / "moco_reach.py"), "--rates",
                        str(tmp_path / "params.json"), str(tmp_path / "points.json"),
                        str(tmp_path / "rates.json")],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    theirs = json.loads((tmp_path / "rates.json").read_text())

    p = model.p_default
    i_w = model.state_index("omega_elbow")
    i_a = [model.state_index(f"a_{name}") for name in names]
    i_f = [model.output_index(f"force_{name}") for name in names]
    for row, osim in zip(points, theirs, strict=True):
        x, u = row[:4], row[4:]
        dx = np.asarray(model.dynamics(x, u, p)).ravel()
        y = np.asarray(model.output_function(x, u, p)).ravel()
        assert osim["omega_dot"] == pytest.approx(dx[i_w], rel=1e-7, abs=1e-7), row
        assert osim["activation_dot"] == pytest.approx(dx[i_a], rel=1e-7, abs=1e-9), row
        assert osim["force"] == pytest.approx(y[i_f], rel=1e-7, abs=1e-7), row
    # the start is held in OpenSim too, and the spring alone gives -k (θ - θ_r) / I at rest
    assert abs(theirs[0]["omega_dot"]) < 1e-6
    inertia = cfg["forearm_inertia"] + cfg["forearm_mass"] * cfg["forearm_com"] ** 2
    assert theirs[1]["omega_dot"] == pytest.approx(
        -0.5 * (math.radians(30.0) - math.radians(107.0)) / inertia, rel=1e-9)
