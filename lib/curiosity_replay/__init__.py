"""Curiosity-driven replay buffers for task-agnostic continual RL (Pathmanathan, Díaz-Rodríguez, Del Ser, 2023).

The library, room by room (each imports only the rooms above it in this list):

* ``curiosity_replay.paths``, ``curiosity_replay.statecheck``: where the project's files are; the checks
  every module shares;
* ``curiosity_replay.algos``: the replay buffers (FIFO, HRB, MTR, HRBTS, HCB and variants), the SNR
  task-boundary detector and the scale-free log-shift one (their base ``StreamDetector``), the curiosity
  ensemble and SAC;
* ``curiosity_replay.tasks``: the paper's schedules and the drifting environments (Gymnasium ids);
* ``curiosity_replay.experiments``: configuration from the Appendix B tables, resumable runs, sweeps, the
  results store, where a folder's runs stand and the command line (``python -m curiosity_replay
  run|sweep|compact|status``);
* ``curiosity_replay.analysis``: phase statistics, buffer composition, detection scores, the bootstrap;
* ``curiosity_replay.integrations``: Stable-Baselines3 (import ``curiosity_replay.integrations.sb3``).

The paper artifact (manifest, notebooks, figures, report) is the separate package ``curiosity_paper``, and
the benchmarks live in the repository's ``benchmarks/``. The names below are the public API. Importing the
package registers the Gymnasium ids (``gymnasium.make("curiosity_replay:curiosity_replay/Pendulum-prolonged-v0")``).
"""

import importlib
from typing import Any

from curiosity_replay.algos.buffers import BUFFER_NAMES, PAPER_BUFFERS, Batch, ReplayBuffer, make_buffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.detector import SNRDetector, detect
from curiosity_replay.algos.sac import SAC, SACConfig
from curiosity_replay.algos.shift_detector import LogShiftDetector, detect_log_shift
from curiosity_replay.algos.stream_detector import StreamDetector
from curiosity_replay.experiments.config import RunConfig, load_config
from curiosity_replay.extras import explain
from curiosity_replay.tasks.envs import SCHEDULED_IDS, make_env
from curiosity_replay.tasks.scheduled import ScheduledEnv
from curiosity_replay.tasks.schedules import Schedule, make_schedule

#: Public names loaded on first use, with their modules: the results store and the run machinery read and
#: write parquet tables (pandas, pyarrow: seconds of import), which a user of the buffers, the detector or
#: the envs never needs. ``tests/test_layers.py`` reads these edges too.
ON_FIRST_USE: dict[str, str] = {
    "ResultsStore": "curiosity_replay.experiments.results",
    "run_experiment": "curiosity_replay.experiments.runner",
    "folder_status": "curiosity_replay.experiments.status",
    "make_jobs": "curiosity_replay.experiments.sweep",
    "run_sweep": "curiosity_replay.experiments.sweep",
}


def __getattr__(name: str) -> Any:
    """A name of :data:`ON_FIRST_USE`, imported from its module the first time it is asked for (PEP 562)."""
    module = ON_FIRST_USE.get(name)
    if module is None:
        raise AttributeError(f"module 'curiosity_replay' has no attribute {name!r}")
    try:
        value = getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as err:  # the run machinery is the extra "experiments"
        raise explain(err, f"curiosity_replay.{name}") from err
    globals()[name] = value
    return value

__all__ = [
    "BUFFER_NAMES", "PAPER_BUFFERS", "Batch", "ReplayBuffer", "make_buffer",
    "CuriosityEnsemble", "SNRDetector", "detect", "LogShiftDetector", "detect_log_shift", "StreamDetector",
    "SAC", "SACConfig",
    "RunConfig", "load_config", "ResultsStore", "run_experiment", "make_jobs", "run_sweep",
    "folder_status",
    "SCHEDULED_IDS", "ScheduledEnv", "make_env", "Schedule", "make_schedule",
]
