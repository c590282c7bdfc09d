"""Reproducible experiments of the paper (Sec. VI-B/C, Figs. 2-4, Table II).

Each experiment is a config dataclass (presets in ``configs/<name>.yaml``, equal
to the defaults here), a list of independent seeded tasks, a parallel run over
them and a run folder with a tidy CSV, summaries, figures, the resolved config
and meta.json (:mod:`.runner`).  Run them with ``visfm experiment NAME`` or
``python scripts/NAME.py``.

=========================  ==================================================
``noise_sweep``            Fig. 2: errors vs pixel noise sigma_u (N_f = 3)
``integration_time``       Fig. 3: errors vs integration time (sigma_u = 0.3 px)
``noise_sweep_bias``       Fig. 2 with an accelerometer bias, 9x9 solvers
``integration_time_bias``  Fig. 3 with an accelerometer bias, 9x9 solvers
``timing``                 Table II: p2o vs o2o time, 5 and 7 stereo frames
``rendered``               Table I / Fig. 5: front-end tracks on rendered images
=========================  ==================================================
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

from ..errors import ConfigError
from .accuracy import (ACCURACY_COLUMNS, IntegrationTimeConfig, NoiseSweepConfig, accuracy_tasks, describe_windows,
                       execute_accuracy, report_accuracy)
from ..config import apply_overrides, dump_yaml, from_mapping, load_config, to_mapping
from .refinement import LM_COLUMNS, LmIterationsConfig, execute_lm, lm_tasks, report_lm
from .rendered import (RENDERED_COLUMNS, RenderedConfig, describe_rendered, execute_rendered, rendered_tasks,
                       report_rendered)
from .runner import Experiment, RunResult, read_results, run_experiment
from .timing import TIMING_COLUMNS, TimingConfig, execute_timing, report_timing, timing_tasks

__all__ = ["EXPERIMENTS", "get_experiment", "Experiment", "RunResult", "run_experiment", "read_results",
           "load_config", "apply_overrides", "from_mapping", "to_mapping", "dump_yaml", "NoiseSweepConfig",
           "IntegrationTimeConfig", "TimingConfig", "LmIterationsConfig", "ACC_BIAS_DEFAULT"]

#: Accelerometer bias of the bias experiments (gtsam sign: measured = true + bias), m/s^2.
ACC_BIAS_DEFAULT = (0.1, -0.1, 0.1)


def _biased(cls):
    base = cls()
    return replace(base, imu=replace(base.imu, acc_bias=ACC_BIAS_DEFAULT),
                   solvers=replace(base.solvers, acc_bias=True))


def _accuracy(name: str, title: str, cls, defaults) -> Experiment:
    return Experiment(name=name, title=title, config_cls=cls, defaults=defaults, tasks=accuracy_tasks,
                      execute=execute_accuracy, columns=ACCURACY_COLUMNS,
                      report=partial(report_accuracy, name=name, title=title), describe=describe_windows)


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    _accuracy("noise_sweep", "Fig. 2: closed-form errors vs tracking noise", NoiseSweepConfig, NoiseSweepConfig),
    _accuracy("integration_time", "Fig. 3: closed-form errors vs integration time", IntegrationTimeConfig,
              IntegrationTimeConfig),
    _accuracy("noise_sweep_bias", "Fig. 2 with accelerometer bias (9x9 solvers)", NoiseSweepConfig,
              partial(_biased, NoiseSweepConfig)),
    _accuracy("integration_time_bias", "Fig. 3 with accelerometer bias (9x9 solvers)", IntegrationTimeConfig,
              partial(_biased, IntegrationTimeConfig)),
    Experiment(name="timing", title="Table II: closed-form build-and-solve time", config_cls=TimingConfig,
               defaults=TimingConfig, tasks=timing_tasks, execute=execute_timing, columns=TIMING_COLUMNS,
               report=report_timing, default_jobs=1),
    Experiment(name="lm_iterations", title="Fig. 4: errors per LM iteration", config_cls=LmIterationsConfig,
               defaults=LmIterationsConfig, tasks=lm_tasks, execute=execute_lm, columns=LM_COLUMNS,
               report=report_lm, describe=describe_windows),
    Experiment(name="rendered", title="Table I / Fig. 5: closed forms on front-end tracks of rendered sequences",
               config_cls=RenderedConfig, defaults=RenderedConfig, tasks=rendered_tasks, execute=execute_rendered,
               columns=RENDERED_COLUMNS, report=report_rendered, describe=describe_rendered),
)}


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``; an unknown name lists the known ones."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ConfigError("experiment", f"one of {', '.join(EXPERIMENTS)}", repr(name)) from None
