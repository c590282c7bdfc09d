"""`visfm experiment rendered` (Table I / Fig. 5): a tiny run (one short low-resolution sequence, a few windows)."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from visfm_gtsam import ConfigError
from visfm_gtsam.experiments import EXPERIMENTS, apply_overrides, get_experiment, load_config, read_results, \
    run_experiment
from visfm_gtsam.experiments.rendered import PAPER_TABLE_I, RenderedConfig, method_names

ROOT = Path(__file__).resolve().parents[2]

TINY = ["sequence.duration=1.0", "sequence.motions=[running]", "rig.width=320", "rig.height=240", "rig.focal=230",
        "windows.step=5", "lm.max_iterations=3"]


def _csv(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_preset_script_and_registration():
    exp = EXPERIMENTS["rendered"]
    assert load_config(exp.config_cls, ROOT / "configs" / "rendered.yaml", base=exp.config_cls()) == exp.defaults()
    assert (ROOT / "scripts" / "rendered.py").is_file()
    cfg = exp.defaults()
    assert [m.value for m in cfg.sequence.motions] == ["walking", "running", "head"]
    assert (cfg.windows.n_frames, cfg.windows.stride, cfg.lm.max_iterations, cfg.frontend.max_tracks) == (5, 3, 15, 200)
    assert [m for m, _, _ in method_names(cfg)] == ["p2o", "o2o", "p2o_gaussian", "p2o_cauchy", "o2o_gaussian",
                                                   "o2o_cauchy", "vio"]
    assert set(PAPER_TABLE_I) == {m for m, _, _ in method_names(cfg)}


@pytest.mark.parametrize("bad, match", [
    ("sequence.motions=[walking, jogging]", "sequence.motions"),
    ("sequence.motions=[walking, walking]", "distinct"),
    ("imu.known_bias=some", "imu.known_bias"),
    ("lm.max_iterations=0", "lm.max_iterations"),
    ("windows.stride=0", "windows.stride"),
])
def test_bad_settings_are_config_errors(bad, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(RenderedConfig(), [bad])


def test_tiny_run(tmp_path):
    exp = get_experiment("rendered")
    cfg = apply_overrides(exp.defaults(), TINY)
    out = tmp_path / "rendered"
    res = run_experiment(exp, cfg, out, jobs=1)
    assert res.n_computed == res.n_tasks == 1
    rows = read_results(out / "results.csv", exp.columns)
    n_methods = len(method_names(cfg))
    assert len(rows) == sum(t.n_rows for t in exp.tasks(cfg)) == 4 * n_methods
    assert all(r["status"] == "ok" for r in rows)
    assert all(math.isfinite(r["v_err_pct"]) and math.isfinite(r["g_err_deg"]) for r in rows)
    # the VIO starts from the true state of the first frame: no error at the first window
    vio0 = next(r for r in rows if r["method"] == "vio" and r["window_id"] == 0)
    assert vio0["v_err_pct"] < 1e-6 and vio0["g_err_deg"] < 1e-6
    # closed forms on real tracks: usable, not exact
    cf = [r for r in rows if r["refinement"] == "none" and r["solver"] != "vio"]
    assert 0 < np.median([r["v_err_pct"] for r in cf]) < 20 and np.median([r["g_err_deg"] for r in cf]) < 3
    assert all(0 < r["iterations"] <= 3 for r in rows if r["refinement"] != "none")
    assert all(r["trk_n"] > 100 and 0 <= r["trk_outliers"] <= r["trk_n"] for r in rows)
    for name in ("summary.csv", "summary_ratios.csv", "summary_table1.csv", "summary_tracker.csv", "rendered.png"):
        assert (out / name).is_file(), name
    assert (out / "rendered.png").stat().st_size > 10_000
    table = {r["method"]: r for r in _csv(out / "summary_table1.csv")}
    assert float(table["p2o"]["running_paper_v_pct"]) == 2.42 and math.isfinite(float(table["p2o"]["running_v_pct"]))
    trk = _csv(out / "summary_tracker.csv")[0]
    assert float(trk["tracks_per_frame"]) > 50 and float(trk["stereo_match_pct"]) > 50
    assert float(trk["f2f_err_median_px"]) < 0.5 and float(trk["track_len_mean"]) > 2
    assert 0 <= float(trk["outlier_pct_after_ransac"]) <= 100 and 0 <= float(trk["outlier_pct_without_ransac"]) <= 100
    # finished tasks are reused
    assert run_experiment(exp, cfg, out, jobs=1).n_computed == 0
