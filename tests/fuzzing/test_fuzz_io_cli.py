"""Robustness of the readers and the `visfm` command line.

* damaged EqVIO / TUM / EuRoC files (dropped columns, NaN and text cells,
  times going back, accelerometer in g, timestamps in seconds, short rows,
  IMU gaps, bad YAML, garbage bytes, broken gzip, truncation, flipped bytes)
  raise DataFormatError / InputError -- or, for byte-level damage that keeps
  the file well-formed, load -- and never anything else;
* bad `visfm init / vio / demo / experiment` argument vectors exit 2 with a
  single `visfm: error:` line on stderr, never a traceback; a vector asking for
  help (-h/--help) exits 0 with the usage on stdout.
"""

import contextlib
import io
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from visfm_gtsam import InputError
from visfm_gtsam.cli import main
from visfm_gtsam.io import read_eqvio
from visfm_gtsam.recording import load_recording
from harness_io import random_bad_argv, random_malformed_file, write_valid_files

FUZZ = dict(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
SEEDS = st.integers(0, 2**63 - 1)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz")
    yield path
    shutil.rmtree(path, ignore_errors=True)  # ~10 000 small files: not worth keeping


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue().strip().splitlines()


@settings(max_examples=1500, **FUZZ)
@given(seed=SEEDS)
def test_damaged_files_raise_data_format_errors(seed, tmp):
    case = random_malformed_file(np.random.default_rng(seed), tmp / "files")
    try:
        case.read()
    except InputError as e:
        assert e.field and "expected" in str(e) and "got" in str(e), case.label
    else:
        assert not case.must_fail, f"{case.label}: loaded"


@settings(max_examples=800, **FUZZ)
@given(seed=SEEDS)
def test_bad_command_lines_exit_2_with_one_line(seed, tmp):
    argv = random_bad_argv(np.random.default_rng(seed), tmp / "cli")
    code, out, err = run_cli(argv)
    if "-h" in argv or "--help" in argv:
        # a help request anywhere exits 0 with the usage on stdout, nothing on stderr
        assert code == 0 and "usage" in out and not err, (argv, code, err)
        return
    # every other vector in the generator has a mistake: exit 2 and one line naming it, never 0 or 1
    assert code == 2, (argv, code, err)
    assert len(err) == 1 and err[0].startswith("visfm: error:"), (argv, err)


@pytest.mark.parametrize("argv, text", [
    (["init"], "--t0"),
    (["init", "--t0", "abc"], "--t0"),
    (["init", "--solver", "p3o", "--t0", "1"], "--solver"),
    (["bogus"], "bogus"),
    ([], "command"),
    (["init", "--t0", "12", "--frames", "100000"], "--frames"),
    (["init", "--t0", "12", "--stride", "1000"], "--frames"),
    (["vio", "--set", "no_such_section.key=1", "--quiet"], ""),
    (["experiment", "--no-such-option"], "error"),
])
def test_command_line_refusals_are_one_line(argv, text):
    code, _, err = run_cli(argv)
    assert code == 2 and len(err) == 1 and err[0].startswith("visfm: error:") and text in err[0], err


def test_help_exits_0():
    code, out, err = run_cli(["init", "--help"])
    assert code == 0 and "--t0" in out and not err


def test_out_under_a_file_is_refused_before_the_run(tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = run_cli(["vio", "--out", str(tmp_path / "f" / "traj.txt"), "--quiet"])
    assert code == 2 and len(err) == 1 and "--out" in err[0]
    code, _, err = run_cli(["vio", "--out", str(tmp_path), "--quiet"])
    assert code == 2 and "folder" in err[0]


def test_sparse_frame_indices_do_not_allocate_by_the_largest(tmp_path):
    paths = write_valid_files(tmp_path, np.random.default_rng(0))
    text = paths["eqvio"].read_text().replace("vision_feature,100.7,0.2,0,4,",
                                              "vision_feature,100.7,0.2,0,10000000000000,")
    paths["eqvio"].write_text(text)
    d = read_eqvio(paths["eqvio"])
    assert d.frame_times.shape == (5,) and d.frame_index.max() == 10**13


def test_load_recording_arguments():
    with pytest.raises(InputError, match="path"):
        load_recording(3)
    with pytest.raises(InputError, match="euroc_pixel_sigma"):
        load_recording(None, euroc_pixel_sigma=-1.0)
