"""The public API as the README shows it, and the layering rules of docs/design.md."""

import subprocess
import sys

import numpy as np

import visfm_gtsam


def test_closed_form_never_imports_gtsam():
    code = ("import sys, numpy as np, visfm_gtsam\n"
            "from visfm_gtsam.sim import SimSequence, make_rig, walking_trajectory\n"
            "seq = SimSequence(walking_trajectory(np.random.default_rng(0)), make_rig(), duration=2.0)\n"
            "w = seq.window(5, 5, 3, rng=np.random.default_rng(1)).window\n"
            "visfm_gtsam.solve_p2o(w); visfm_gtsam.solve_o2o(w); visfm_gtsam.estimate_gyro_bias(w)\n"
            "assert 'gtsam' not in sys.modules, 'gtsam imported by the closed form'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_contract_names_are_exported():
    for name in ("ImuData", "Camera", "Rig", "Observations", "Window", "solve_p2o", "solve_o2o", "ClosedFormResult",
                 "VisfmError", "InputError", "refine", "RefineConfig", "RefineResult", "IterationRecord",
                 "export_for_smoother", "VioSmoother", "estimate_gyro_bias"):
        assert hasattr(visfm_gtsam, name), name


def test_readme_python_example_runs():
    """The calls of README "Using it from Python", on a synthetic window."""
    import gtsam

    from visfm_gtsam import estimate_gyro_bias, solve_o2o, solve_p2o
    from visfm_gtsam.graph import RefineConfig, export_for_smoother, refine
    from visfm_gtsam.graph.build import preintegrate
    from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
    from visfm_gtsam.sim.stream import simulate_stream

    s = simulate_stream(np.random.default_rng(3), duration=4.0, sigma_px=0.5)
    window = s.window(10, 7, 3)
    res = solve_p2o(window, acc_bias=False, gravity=9.81)
    assert res.ok and abs(np.linalg.norm(res.g0) - 9.81) < 1e-12 and solve_o2o(window).ok
    est = estimate_gyro_bias(window)
    rr = refine(window, est.result, RefineConfig())
    assert rr.ok and rr.trace[0].iteration == 0
    h = export_for_smoother(rr)
    isam = gtsam.ISAM2()
    isam.update(h.priors, h.initial)
    pim = preintegrate(s.imu, h.time, h.time + 0.1, h.params, h.bias)
    pred = pim.predict(h.navstate, h.bias)
    assert np.all(np.isfinite(pred.velocity()))
    sm = VioSmoother.from_refine(rr, window, SmootherConfig(seed="graph"))
    sm.add_imu(s.imu.t, s.imu.gyro, s.imu.acc)
    last = None
    for f in s.frames:
        if f.t > h.time:
            last = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
    assert last is not None and np.all(np.isfinite(last.p_w))
    assert sm.covariance()["pose"].shape == (6, 6) and len(sm.keyframe_states()) > 3


def test_readme_python_examples_run_verbatim_on_the_embedded_real_data():
    """Every ```python block of the README, executed in order in one namespace, on the real data."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    ns: dict = {}
    for i, code in enumerate(blocks):
        exec(compile(code, f"README.md python block {i + 1}", "exec"), ns)
    out, rr, traj, rows = ns["out"], ns["rr"], ns["traj"], ns["rows"]
    assert out.ok and out.status == "ok"  # initialise_window at t0 = 12 s
    assert rr.ok and rr.converged  # refine(window, seed) with the default RefineConfig; measured 26 iterations
    assert abs(np.linalg.norm(out.g0) - 9.81) < 1e-9
    assert len(traj) > 20 and np.all(np.isfinite(rows)) and rows[0, 0] > 1.4e9  # dataset clock


def test_raise_for_status_turns_a_status_into_an_exception():
    import pickle

    import pytest

    from visfm_gtsam import DegenerateWindowError, Status, solve_p2o
    from visfm_gtsam.sim import SimSequence, constant_velocity_trajectory, make_rig, walking_trajectory

    seq = SimSequence(constant_velocity_trajectory(), make_rig(stereo=False), duration=2.0)
    res = solve_p2o(seq.window(5, 7, 3, rng=np.random.default_rng(0)).window)
    assert not res.ok
    with pytest.raises(DegenerateWindowError) as e:
        res.raise_for_status()
    assert e.value.status is res.status and e.value.reason == res.reason and str(res.status) in str(e.value)
    assert pickle.loads(pickle.dumps(e.value)).status == res.status
    good = SimSequence(walking_trajectory(np.random.default_rng(0)), make_rig(), duration=2.0).window(
        5, 5, 3, rng=np.random.default_rng(1)).window
    assert solve_p2o(good).raise_for_status().status is Status.OK


# ----------------------------------------------------------------------------- layering

#: Stages bottom up (docs/design.md, "Layout"): a module may import its own rank or below.
_RANK = {
    "errors": 0, "_checks": 0, "lie": 0, "types": 0, "states": 0, "backend": 0, "_kernels": 0,
    "kinematics": 0, "metrics": 0, "config": 0, "imu_noise": 0,
    "closed_form": 1, "io": 1,
    "sim": 2, "frontend": 2,
    "graph": 3,
    "vio": 4,
    "recording": 5, "warmup": 5, "experiments": 5, "viewer": 5,
    "cli": 6,
}


def _package_imports():
    """{module: {imported module, ...}} over every import statement of the package, function-level included."""
    import ast
    from pathlib import Path

    root = Path(visfm_gtsam.__file__).parent
    graph = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        name = ".".join(parts)
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = parts if is_pkg else parts[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if mod.startswith("visfm_gtsam"):
                    deps.add(mod)
                    deps.update(f"{mod}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("visfm_gtsam"))
        graph[name] = deps
    return graph


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_has_a_stage():
    for mod in _package_imports():
        if mod != "visfm_gtsam":
            assert _stage(mod) in _RANK, f"{mod}: add its stage to _RANK (and to docs/design.md)"


def test_imports_point_down_the_pipeline():
    bad = []
    for mod, deps in _package_imports().items():
        if mod == "visfm_gtsam":  # the package's lazy public exports
            continue
        for dep in deps:
            s = _stage(dep)
            if s is None or s not in _RANK:
                continue
            if _RANK[s] > _RANK[_stage(mod)]:
                bad.append(f"{mod} imports {dep}")
    assert not bad, bad


def test_no_import_cycle():
    graph = _package_imports()
    mods = set(graph)
    # an edge to one's own parent package (``from . import x``) is not a cycle: the package is initialised first
    edges = {m: {d for d in deps if d in mods and d != m and not m.startswith(d + ".")} for m, deps in graph.items()}
    edges.pop("visfm_gtsam", None)
    for m in edges:
        edges[m].discard("visfm_gtsam")
    state = {}

    def visit(m, stack):
        state[m] = 1
        for d in edges.get(m, ()):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack + [m, d]))
            if d not in state:
                visit(d, stack + [m])
        state[m] = 2

    for m in edges:
        if m not in state:
            visit(m, [])


def test_no_test_harness_in_the_package():
    from pathlib import Path

    root = Path(visfm_gtsam.__file__).parent
    assert not [p for p in root.rglob("*.py") if "fuzz" in p.name or p.name.startswith("test_")]
