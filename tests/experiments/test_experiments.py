"""Experiment runner: configs, seeding, executors, run folders, CLI (tiny configs, a few seconds)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from visfm_gtsam import ConfigError
from visfm_gtsam.cli import main as visfm_main
from visfm_gtsam.experiments import (EXPERIMENTS, IntegrationTimeConfig, NoiseSweepConfig, apply_overrides,
                                     from_mapping, get_experiment, load_config, read_results, run_experiment)
from visfm_gtsam.experiments.accuracy import SolverName
from visfm_gtsam.experiments.scene import realisation_rngs, realisation_seed

ROOT = Path(__file__).resolve().parents[2]

#: overrides that make every experiment a few tasks of a few realisations
TINY = {
    "noise_sweep": ["windows.step=150", "windows.realisations=2", "noise.sigma_px=[0, 0.3]"],
    "noise_sweep_bias": ["windows.step=150", "windows.realisations=2", "noise.sigma_px=[0.3]"],
    "integration_time": ["windows.step=150", "windows.realisations=2", "windows.strides=[1, 3]"],
    "integration_time_bias": ["windows.step=150", "windows.realisations=2", "windows.strides=[3]"],
    "timing": ["windows.step=150", "timing.repeats=1", "windows.n_points=60"],
    "lm_iterations": ["windows.step=150", "windows.realisations=1", "lm.max_iterations=4", "windows.n_points=40"],
}
ERROR_COLUMNS = ("v_err_pct", "g_err_deg", "p_err_pct", "bias_err")


def tiny(name, extra=()):
    exp = get_experiment(name)
    return exp, apply_overrides(exp.defaults(), TINY[name] + list(extra))


def errors_by_key(rows):
    """Error columns per row key; NaN (no bias estimated) as None so that equal tables compare equal."""
    return {(r["task"], r.get("realisation", 0), r["solver"], r["gravity_constraint"]):
            tuple(None if np.isnan(r[c]) else r[c] for c in ERROR_COLUMNS if c in r) for r in rows}


def test_every_experiment_has_a_preset_equal_to_its_defaults():
    # the paper's experiments are smoke-tested here; any other registered experiment has its own test file
    others = set(EXPERIMENTS) - set(TINY)
    assert set(TINY) <= set(EXPERIMENTS)
    for name in others:
        assert (ROOT / "tests" / "experiments" / f"test_{name}_experiment.py").is_file(), name
    for name, exp in EXPERIMENTS.items():
        cfg = load_config(exp.config_cls, ROOT / "configs" / f"{name}.yaml", base=exp.config_cls())
        assert cfg == exp.defaults(), name
        assert (ROOT / "scripts" / f"{name}.py").is_file()


@pytest.mark.parametrize("name", list(TINY))
def test_smoke_every_experiment(name, tmp_path):
    exp, cfg = tiny(name)
    res = run_experiment(exp, cfg, tmp_path / name, jobs=2)
    assert res.n_computed == res.n_tasks > 0
    with (tmp_path / name / "results.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header == [c for c, _ in exp.columns]
    rows = read_results(tmp_path / name / "results.csv", exp.columns)
    assert len(rows) == sum(t.n_rows for t in exp.tasks(cfg))
    assert all(r["status"] == "ok" for r in rows)
    assert all(np.isfinite(r["v_err_pct"]) and np.isfinite(r["g_err_deg"]) for r in rows)
    pngs = list((tmp_path / name).glob("*.png"))
    assert len(pngs) == 1 and pngs[0].stat().st_size > 10_000
    assert (tmp_path / name / "summary.csv").is_file()
    meta = json.loads((tmp_path / name / "meta.json").read_text())
    for key in ("seed", "version", "command", "start_time", "end_time", "wall_time_s", "jobs", "loadavg_start"):
        assert key in meta
    assert meta["jobs"] == 2 and meta["tasks_computed"] == res.n_tasks
    if name.endswith("_bias"):
        assert all(r["acc_bias"] and np.isfinite(r["bias_err"]) for r in rows)
    if name == "timing":
        assert {r["solver"] for r in rows} == {"p2o-numba", "p2o-numpy", "o2o"}
        with (tmp_path / name / "summary.csv").open() as fh:
            summ = list(csv.DictReader(fh))
        assert all(float(s["o2o_over_total_median"]) > 0 for s in summ)
    elif name == "lm_iterations":
        assert (tmp_path / name / "summary_iterations.csv").is_file()
    else:
        assert (tmp_path / name / "summary_ratios.csv").is_file()


def test_results_do_not_depend_on_jobs_or_order(tmp_path):
    exp, cfg = tiny("noise_sweep")
    run_experiment(exp, cfg, tmp_path / "a", jobs=1)
    run_experiment(exp, cfg, tmp_path / "b", jobs=2)
    a = read_results(tmp_path / "a" / "results.csv", exp.columns)
    b = read_results(tmp_path / "b" / "results.csv", exp.columns)
    assert [r["task"] for r in a] == [r["task"] for r in b]
    assert errors_by_key(a) == errors_by_key(b)
    # the seed in a row rebuilds that realisation on its own
    r = a[0]
    assert r["seed"] == realisation_seed(cfg.seed, r["window_id"], r["realisation"])
    x = realisation_rngs(r["seed"])[0].uniform()
    assert x == realisation_rngs(r["seed"])[0].uniform()


def test_sigma_levels_share_the_draws():
    """Common random numbers: at sigma = 0 only IMU noise remains, and the depths do not move with sigma."""
    from visfm_gtsam.experiments.scene import build_sequence, simulate

    cfg = NoiseSweepConfig()
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    seed = realisation_seed(cfg.seed, 40, 0)
    a, b = (simulate(seq, cfg.imu, 40, 5, 3, task_seed=seed, sigma_px=s, n_points=100, reference=cfg.windows.reference)
            for s in (0.0, 0.3))
    assert np.array_equal(a.truth.depth_ref, b.truth.depth_ref)
    assert np.array_equal(a.window.imu.acc, b.window.imu.acc)


def test_dask_local_cluster_matches_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    exp, cfg = tiny("noise_sweep")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        res = run_experiment(exp, cfg, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert res.n_computed == res.n_tasks
    meta = json.loads((tmp_path / "dask" / "meta.json").read_text())
    assert meta["scheduler"].startswith("tcp://") and meta["pool"].startswith("dask")
    run_experiment(exp, cfg, tmp_path / "local", jobs=1)
    a = read_results(tmp_path / "dask" / "results.csv", exp.columns)
    b = read_results(tmp_path / "local" / "results.csv", exp.columns)
    assert errors_by_key(a) == errors_by_key(b)
    assert (tmp_path / "dask" / "noise_sweep.png").is_file()


def test_run_folder_is_reused_unless_overwrite(tmp_path):
    exp, cfg = tiny("integration_time")
    out = tmp_path / "run"
    first = run_experiment(exp, cfg, out, jobs=1)
    before = read_results(out / "results.csv", exp.columns)
    text = (out / "results.csv").read_text()
    again = run_experiment(exp, cfg, out, jobs=1)
    assert again.n_computed == 0 and again.n_reused == first.n_tasks
    assert (out / "results.csv").read_text() == text
    meta = json.loads((out / "meta.json").read_text())
    assert meta["tasks_computed"] == 0 and len(meta["history"]) == 1
    # an interrupted run: the last task is incomplete -> only it is recomputed
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-3]) + lines[-3][: len(lines[-3]) // 2])
    resumed = run_experiment(exp, cfg, out, jobs=1)
    assert resumed.n_computed == 1
    assert errors_by_key(read_results(out / "results.csv", exp.columns)) == errors_by_key(before)
    # another config in the same folder is refused; --overwrite recomputes everything
    other = apply_overrides(cfg, ["seed=7"])
    with pytest.raises(ConfigError, match="another config"):
        run_experiment(exp, other, out, jobs=1)
    fresh = run_experiment(exp, other, out, jobs=1, overwrite=True)
    assert fresh.n_computed == fresh.n_tasks
    assert errors_by_key(read_results(out / "results.csv", exp.columns)) != errors_by_key(before)


def test_unknown_yaml_key_lists_the_valid_ones(tmp_path):
    with pytest.raises(ConfigError) as e:
        from_mapping(NoiseSweepConfig, {"windows": {"stepp": 3}})
    msg = str(e.value)
    assert "windows.stepp" in msg and "n_frames" in msg and "realisations" in msg and "stride" in msg
    with pytest.raises(ConfigError, match="valid keys: seed, sequence, rig, imu, windows, noise, solvers"):
        from_mapping(NoiseSweepConfig, {"nosie": {}})
    p = tmp_path / "c.yaml"
    p.write_text("windows:\n  step: 3\n  typo: 1\n")
    with pytest.raises(ConfigError, match="typo"):
        load_config(NoiseSweepConfig, p)
    p.write_text("windows:\n  step: 3\nnoise:\n  sigma_px: [0.1, 0.2]\n")
    cfg = load_config(NoiseSweepConfig, p, base=NoiseSweepConfig())
    assert cfg.windows.step == 3 and cfg.noise.sigma_px == (0.1, 0.2) and cfg.windows.n_frames == 5


def test_set_overrides_are_coerced_to_the_field_type():
    cfg = apply_overrides(NoiseSweepConfig(), ["noise.sigma_px=0.2", "windows.step=8", "rig.stereo=false",
                                               "solvers.names=[p2o]", "imu.acc_bias=[0.1, 0, -0.1]", "seed=3"])
    assert cfg.noise.sigma_px == (0.2,) and isinstance(cfg.noise.sigma_px[0], float)
    assert cfg.windows.step == 8 and cfg.rig.stereo is False and cfg.seed == 3
    assert cfg.solvers.names == (SolverName.P2O,) and cfg.imu.acc_bias == (0.1, 0.0, -0.1)
    cfg = apply_overrides(NoiseSweepConfig(), ["imu.gyro_noise_density=1e-5", "imu.gyro_bias=[1e-5, 0, 0]"])
    assert cfg.imu.gyro_noise_density == 1e-5 and cfg.imu.gyro_bias == (1e-5, 0.0, 0.0)
    cfg = apply_overrides(IntegrationTimeConfig(), ["noise.sigma_px=0.2", "windows.strides=[2,4]"])
    assert cfg.noise.sigma_px == 0.2 and cfg.windows.strides == (2, 4)


@pytest.mark.parametrize("bad, match", [
    ("windows.stepp=3", "valid keys of windows: n_frames"),
    ("nope.x=1", "valid keys: seed"),
    ("windows.step=abc", "windows.step: expected an integer"),
    ("imu.rate=fast", "imu.rate: expected a number"),
    ("windows.step=2.5", "windows.step: expected an integer"),
    ("rig.stereo=maybe", "rig.stereo: expected true or false"),
    ("solvers.names=[p2o, p3o]", "one of 'p2o', 'o2o'"),
    ("imu.acc_bias=[1, 2]", "imu.acc_bias: expected a list of 3 values"),
    ("windows.realisations=0", "windows.realisations: expected an integer >= 1"),
    ("noise.sigma_px=[-0.1]", "noise.sigma_px"),
    ("windows=3", "a whole section"),
    ("seed", "KEY=VALUE"),
])
def test_bad_set_is_a_config_error(bad, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(NoiseSweepConfig(), [bad])


def test_cli_list_unknown_name_and_bad_set(capsys, tmp_path):
    assert visfm_main(["experiment", "--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in EXPERIMENTS)
    assert visfm_main(["experiment", "no_such_thing"]) == 2
    err = capsys.readouterr().err
    assert "no_such_thing" in err and all(name in err for name in EXPERIMENTS)
    assert visfm_main(["experiment", "noise_sweep", "--set", "windows.stepp=1", "--out", str(tmp_path)]) == 2
    assert "valid keys of windows" in capsys.readouterr().err
    assert visfm_main(["experiment", "timing", "--print-config", "--set", "timing.repeats=2"]) == 0
    assert "repeats: 2" in capsys.readouterr().out


def test_cli_runs_an_experiment(capsys, tmp_path):
    args = ["experiment", "noise_sweep_bias", "--out", str(tmp_path / "r"), "--jobs", "1", "--no-progress"]
    for s in TINY["noise_sweep_bias"]:
        args += ["--set", s]
    assert visfm_main(args) == 0
    assert "computed" in capsys.readouterr().out
    assert (tmp_path / "r" / "noise_sweep_bias.png").is_file()
    assert visfm_main(args + ["--overwrite"]) == 0


def test_script_wrapper_is_the_same_command():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "integration_time.py"), "--print-config",
                          "--set", "windows.strides=[2]"], capture_output=True, text=True, check=True).stdout
    assert "strides: [2]" in out
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "timing.py"), "--set", "timing.nope=1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "valid keys of timing" in bad.stderr


def test_publish_copies_summaries_and_builds_the_headline(tmp_path):
    from visfm_gtsam.experiments.publish import headline_markdown, publish

    runs = tmp_path / "runs"
    for name in ("noise_sweep", "timing"):
        exp, cfg = tiny(name)
        run_experiment(exp, cfg, runs / name, jobs=1)
    files = publish(runs, tmp_path / "docs")
    names = {p.name for p in files}
    assert {"noise_sweep.png", "timing.png", "noise_sweep_summary.csv", "noise_sweep_ratios.csv",
            "timing_summary.csv", "timing_meta.json"} <= names
    text = headline_markdown(runs, 0.3)
    assert "sigma_u = 0.3 px" in text and "| on |" in text and "| off |" in text
    assert "p2o-numba" in text and "Run times" in text


def test_biased_p2o_is_the_dense_least_squares_of_eq5():
    """The large 9x9 errors of the bias sweeps belong to the model: p2o equals the dense solve of eq. (5)."""
    from visfm_gtsam import solve_p2o
    from visfm_gtsam.experiments.scene import build_sequence, simulate
    from visfm_gtsam.kinematics import ImuKinematics

    cfg = get_experiment("noise_sweep_bias").defaults()
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    sw = simulate(seq, cfg.imu, 100, 5, 3, task_seed=realisation_seed(cfg.seed, 100, 0), sigma_px=0.3,
                  n_points=40, reference=cfg.windows.reference)
    w, o = sw.window, sw.window.obs
    k = ImuKinematics(w.imu, w.t0, w.t_end, backend="numpy").at(o.t)
    R_ic = np.stack([w.rig[c].R_imu_cam for c in o.cam])
    p_ic = np.stack([w.rig[c].p_imu_cam for c in o.cam])
    u = np.column_stack([o.xy, np.ones(len(o))])
    q = np.einsum("nij,njk,nk->ni", k.R, R_ic, u / np.linalg.norm(u, axis=1)[:, None])
    _, pinv = np.unique(o.point_id, return_inverse=True)
    n, m = len(o), pinv.max() + 1
    # rows: dt v0 + dt^2/2 g0 - B b_a - m_j + lambda q = -S - R p_imu_cam  (gtsam bias sign)
    A = np.zeros((n, 3, 9 + 3 * m + n))
    idx = np.arange(3)
    A[:, idx, idx] = k.dt[:, None]
    A[:, idx, 3 + idx] = 0.5 * k.dt[:, None] ** 2
    A[:, :, 6:9] = -k.B
    rows = np.arange(n)
    for j in range(3):
        A[rows, j, 9 + 3 * pinv + j] = -1.0
    A[rows, :, 9 + 3 * m + rows] = q
    rhs = -k.S - np.einsum("nij,nj->ni", k.R, p_ic)
    x = np.linalg.lstsq(A.reshape(3 * n, -1), rhs.reshape(-1), rcond=None)[0]
    for backend in ("numpy", "numba"):
        r = solve_p2o(w, acc_bias=True, gravity=None, backend=backend)
        assert np.allclose(r.v0, x[0:3], atol=1e-7) and np.allclose(r.g0, x[3:6], atol=1e-6)
        assert np.allclose(r.acc_bias, x[6:9], atol=1e-6)


def test_lm_iterations_rows_start_at_the_closed_form(tmp_path):
    """Iteration 0 of every LM curve is the closed-form solve of the same realisation; padded rows repeat the end."""
    from visfm_gtsam import NO_GATES, solve_p2o
    from visfm_gtsam.experiments.scene import build_sequence, simulate
    from visfm_gtsam.metrics import velocity_error

    exp, cfg = tiny("lm_iterations")
    run_experiment(exp, cfg, tmp_path / "lm", jobs=1)
    rows = read_results(tmp_path / "lm" / "results.csv", exp.columns)
    r0 = next(r for r in rows if r["solver"] == "p2o" and r["iteration"] == 0 and not r["gyro_bias_estimated"])
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    sw = simulate(seq, cfg.imu, r0["window_id"], cfg.windows.n_frames, cfg.windows.stride, task_seed=r0["seed"],
                  sigma_px=cfg.noise.sigma_px, n_points=cfg.windows.n_points, reference=cfg.windows.reference)
    assert abs(100 * velocity_error(solve_p2o(sw.window, gates=NO_GATES).v0, sw.truth.v0) - r0["v_err_pct"]) < 1e-9
    curve = sorted((r for r in rows if r["task"] == r0["task"] and r["solver"] == "p2o"
                    and not r["gyro_bias_estimated"] and r["realisation"] == 0), key=lambda r: r["iteration"])
    errs = [r["error"] for r in curve]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:]))  # LM never increases the error
    with (tmp_path / "lm" / "summary_iterations.csv").open() as fh:
        counts = list(csv.DictReader(fh))
    assert {c["solver"] for c in counts} == {"p2o", "o2o"} and "v_err_pct_to_floor" in counts[0]
