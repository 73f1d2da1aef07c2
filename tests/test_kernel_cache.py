"""Compiled kernels: named, loaded from numba's disk cache, unchanged bit for bit.

The digests below were computed with the closure-based kernels of commit 3133618
(before the kernels became cacheable module-level functions) on this project's x86-64
machine: the new kernels must reproduce every recorded sample exactly.  (A different
CPU architecture or libm could legitimately change the last bits; then regenerate
them from that commit on that platform.)
"""
import hashlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sommer_twin.physics import MODELS, cardan_driveline, get_model, jeffcott_shaft, lateral_rotor, motor
from sommer_twin.physics import integrator
from sommer_twin.physics.integrator import Kernels, advance_motor
from sommer_twin.physics.motor import drive_array
from sommer_twin.simulation.profiles import InputProfile
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate

ROOT = Path(__file__).resolve().parents[1]

#: scenario, overrides, command: sha256[:24] of (run records, advance_structure, advance_motor)
GOLDEN = {
    ("first_kind_lateral", (), 30.0): (
        "973a630e41657a5841b00f81", "7e47fd3cc0e1bc99831da71c", "09d1a5614ac9a8626ba9187d"),
    ("first_kind_torsional", (), 480.0): (
        "c94f540ae990ca3808890a8d", "7d0ac1cb33673d507b232adf", "66b565d1c0c8a035cb04539c"),
    ("first_kind_torsional", (("drive.kind", "motor"),), 1400.0): (
        "b1be6ffb86526efff939245f", "7d0ac1cb33673d507b232adf", "d71c61e46e553b6d6165eda3"),
    ("second_kind", (), 83.1): (
        "53448826ddcd7a98d8cf8b22", "f5bef2141ee937b849fb1e4e", "efb3df5ac035b3601471b4ca"),
    ("second_kind_kappa04", (), 102.0): (
        "241640bb430eb477667d8985", "d9215134f5d9baa9ba796ae6", "50d72a23611a0a74a5fe710f"),
    ("third_kind", (), 80.0): (
        "5bfabfa432ce9e8d50c90290", "86a4a25be6b9b681055bc542", "1d31bd7f93c2d9547c8566c3"),
    ("third_kind_c100", (), 78.0): (
        "4d1c42e653aa5831f5606819", "f8d2b97fb461d076486e76c0", "5709ab9fc1ee8ce9465493c2"),
}


def _digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


@pytest.mark.parametrize("case", list(GOLDEN), ids=lambda c: c[0] + "".join(f",{k}={v}" for k, v in c[1]))
def test_kernels_bit_for_bit_as_before(case):
    name, overrides, command = case
    sc = load_scenario(name, dict(overrides))
    # a 0.5 s ramp then hold: schedule interpolation, motor and structure all exercised
    r = simulate(sc, InputProfile.ramp(command / 0.5, command), duration=2.0)
    s = sc.initial_state()[:-1].copy()
    s[sc.model.spin_index] += 50.0
    loads = [sc.model.kernels.advance_structure(s, k * 1e-3, 2e-4, 5, 0.3 + 1e-4 * k, 0.2, -0.1, 0.01,
                                                s[sc.model.spin_index], sc.structure.to_array())
             for k in range(300)]
    current, rows = 0.0, []
    for k in range(300):
        current, torque = advance_motor(current, k * 1e-3, 2e-4, 5, np.array([0.0, 0.1]),
                                        np.array([0.0, command]), 50.0 + 0.1 * k, 1.0, -0.5,
                                        drive_array(sc.drive))
        rows.append((current, torque))
    got = (_digest(r.time, r.states, r.command, r.drive_torque, r.load_torque),
           _digest(s, loads), _digest(rows))
    assert got == GOLDEN[case]


def test_kernels_are_named_and_bound_per_structure():
    for model in MODELS.values():
        k = model.kernels
        assert k._fields == Kernels._fields == ("run", "advance_structure", "advance_motor")
        assert k.run is k[0] and k.advance_structure is k[1] and k.advance_motor is k[2]
    assert get_model("jeffcott_shaft").kernels.run is integrator.run_jeffcott_shaft
    assert get_model("lateral_rotor").kernels.advance_structure is integrator.advance_lateral_rotor
    with pytest.raises(ValueError, match="no compiled kernels"):
        integrator.kernels_for(motor, 1, 0)
    # the closure factory's signature, for callers holding a model's derivative
    assert integrator.make_kernels(cardan_driveline.derivative, 5, 1) == get_model("cardan_driveline").kernels
    with pytest.raises(ValueError, match="no compiled kernels"):
        integrator.make_kernels(motor.motor_derivative, 1, 0)
    with pytest.raises(ValueError, match="state layout"):
        integrator.kernels_for(jeffcott_shaft, 5, 5)


def test_entry_points_depend_on_every_file_they_compile_in():
    """The cache stamp of the stepping kernels covers the structure and motor files."""
    wanted = {Path(m.__file__).name for m in (lateral_rotor, cardan_driveline, jeffcott_shaft, motor)}
    wanted |= {"compile.py"}
    for k in (integrator.run_jeffcott_shaft, integrator.advance_cardan_driveline, integrator.run_lateral_rotor):
        assert wanted <= {Path(p).name for p in k.py_func._kernel_dependencies}
    assert "motor.py" in {Path(p).name for p in advance_motor.py_func._kernel_dependencies}


def test_a_new_process_loads_the_kernel_from_the_disk_cache():
    simulate(load_scenario("second_kind"), 60.0, duration=0.01)  # compile or load, and save
    code = textwrap.dedent("""
        import json
        from sommer_twin.physics import integrator
        from sommer_twin.simulation.scenario import load_scenario
        from sommer_twin.simulation.transient import simulate
        simulate(load_scenario("second_kind"), 60.0, duration=0.01)
        st = integrator.run_jeffcott_shaft.stats
        print(json.dumps([sum(st.cache_hits.values()), sum(st.cache_misses.values())]))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    hits, misses = json.loads(out.stdout.strip().splitlines()[-1])
    assert (hits, misses) == (1, 0)


def test_editing_a_dependency_recompiles_the_caller(tmp_path):
    """numba alone keys a cache entry on the caller's own file; ``depends`` adds the callee's."""
    pkg = tmp_path / "kpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(
        "from sommer_twin.physics.compile import kernel\n\n@kernel\ndef f(x):\n    return x + 1.0\n")
    (pkg / "caller.py").write_text(
        "from sommer_twin.physics.compile import kernel\nfrom . import callee\n\n"
        "@kernel(depends=(callee,))\ndef g(x):\n    return 10.0 * callee.f(x)\n")
    code = "from kpkg.caller import g; print(g(1.0), sum(g.stats.cache_hits.values()))"
    env = {"PYTHONPATH": f"{tmp_path}:{ROOT}", "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}

    def run():
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
        assert out.returncode == 0, out.stderr
        value, hits = out.stdout.split()
        return float(value), int(hits)

    assert run() == (20.0, 0)  # compiled and saved
    assert run() == (20.0, 1)  # loaded from the cache
    (pkg / "callee.py").write_text(
        "from sommer_twin.physics.compile import kernel\n\n@kernel\ndef f(x):\n    return x + 2.0\n")
    assert run() == (30.0, 0)  # the edited callee is compiled in, not the stale code
