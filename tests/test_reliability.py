"""Issue 15: nothing runs code it was not given, and no compute is lost.

One test (or a few) per defect of the issue, named after it: crafted checkpoints, unwritable results
paths, corrupt checkpoints, concurrent sweeps, tampered states, corrupt sidecars, NaN in SAC, and the
smaller argument checks. The fault-injection sweep (SIGKILL at random moments) is in
``tests/test_fault_injection.py`` (slow).
"""

from __future__ import annotations

import copy
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.detector import SNRDetector
from curiosity_replay.algos.sac import SAC
from curiosity_replay.experiments.results import (
    CorruptResultsError,
    ResultsPathError,
    ResultsStore,
    RunLock,
    RunLockedError,
    atomic_write_bytes,
    atomic_write_parquet,
    run_id,
)
from curiosity_replay.experiments.runner import Experiment, RunSpec, run_experiment
from curiosity_replay.experiments.sweep import Job, make_jobs, parse_buffers, parse_seeds, run_job
from helpers import push_stream
from sweep_process import SWEEP_ENV, sweep_command

#: A tiny run: the smoke profile at T = 600 with narrow networks (seconds; its numbers mean nothing).
TINY = (("sac.hidden", (32, 32)), ("time_scale", 0.004))


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread, as the runner uses (``run_experiment(threads=1)``): many threads on a busy 2-core
    machine make these few hundred SAC updates minutes instead of seconds."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def tiny_spec(buffer: str = "hrbts", seed: int = 0) -> RunSpec:
    return RunSpec("pendulum", "prolonged", buffer, seed, "smoke", TINY)


def same(a, b, path=""):
    """Recursively identical states (tensors and arrays bit for bit, NaN equal to NaN)."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, set(a) ^ set(b))
        for k in a:
            same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), path
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), path
    elif isinstance(a, float) and a != a:
        assert b != b, path
    else:
        assert a == b, (path, a, b)


def run_state(exp: Experiment, evals: bool = True) -> dict:
    state = exp.state_dict()
    state.pop("elapsed_s")
    state.pop("segments")  # provenance: commits, CPU and wall times, not numerics
    if not evals:
        state.pop("eval_env_rngs")
    return state


def step_to(exp: Experiment, t: int) -> None:
    while exp.t < t:
        exp.step()


# ---------------------------------------------------------------------------------- defect 1
class _CreatesAFile:
    """Unpickling this object opens (creates) ``path``: what a hostile checkpoint would do with os.system."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def test_crafted_checkpoint_does_not_execute_code(tmp_path, capsys):
    exp = Experiment(tiny_spec("fifo"), ResultsStore(tmp_path / "results"))
    marker = tmp_path / "pwned"
    exp.checkpoint_path.parent.mkdir(parents=True)
    torch.save({"run_id": exp.rid, "payload": _CreatesAFile(marker)}, exp.checkpoint_path)
    assert exp.load_checkpoint() is False
    assert not marker.exists(), "reading the checkpoint ran code"
    aside = list(exp.checkpoint_path.parent.glob("checkpoint.pt.corrupt-*"))
    assert len(aside) == 1 and not exp.checkpoint_path.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(exp.checkpoint_path) in err[0] and "restarting" in err[0]
    assert exp.t == 0


def test_no_unsafe_loader_in_the_tree():
    """No file the project reads goes through pickle, weights_only=False, allow_pickle or eval."""
    lib = Path(__file__).resolve().parents[1] / "lib" / "curiosity_replay"
    for path in lib.rglob("*.py"):
        text = path.read_text()
        for bad in ("weights_only=False", "allow_pickle=True", "pickle.load", "eval(", "exec("):
            assert bad not in text, f"{path} uses {bad}"


def test_legacy_checkpoint_resumes_bit_identically(tmp_path):
    """A checkpoint of the earlier format (pickled numpy arrays and a RunLogs object, as main's code wrote
    it) resumes under the safe loader to exactly the state an uninterrupted run reaches."""
    spec = tiny_spec("hrbts")
    torch.use_deterministic_algorithms(True)
    a = Experiment(spec, ResultsStore(tmp_path / "a"))
    a.evaluate(0)
    a.snapshot(0)
    step_to(a, 200)  # an episode boundary (Pendulum episodes are 200 steps)
    assert a.loop.episode_over
    legacy = a.state_dict()
    legacy["delay"], legacy["logs"] = list(a.loop.delay), a.loop.logs  # the first format's layout
    legacy["env_rng"] = legacy.pop("env_rngs")["env"]  # the training env's generator alone
    del legacy["eval_env_rngs"]
    b = Experiment(spec, ResultsStore(tmp_path / "b"))
    b.checkpoint_path.parent.mkdir(parents=True)
    torch.save(legacy, b.checkpoint_path)  # pickles numpy arrays and the RunLogs object, like the old code
    assert b.load_checkpoint() is True
    # Pendulum reseeds every evaluation episode: the evaluation envs' generators restored or not, they agree.
    same(run_state(a, evals=False), run_state(b, evals=False))
    step_to(a, 260)
    step_to(b, 260)
    same(run_state(a, evals=False), run_state(b, evals=False))


class _Killed(Exception):
    pass


def kill_at(monkeypatch: pytest.MonkeyPatch, spec: RunSpec, store: ResultsStore, t: int, every: int) -> None:
    """Train ``spec`` with a checkpoint every ``every`` steps and stop it like a kill when it reaches step
    ``t`` (Experiment.step raises), leaving the checkpoint behind."""
    original = Experiment.step

    def step(self):
        if self.t == t:
            raise _Killed
        return original(self)

    monkeypatch.setattr(Experiment, "step", step)
    with pytest.raises(_Killed):
        Experiment(spec, store).run(checkpoint_every=every, progress=False)
    monkeypatch.setattr(Experiment, "step", original)


def test_hopper_frequent_hcb_evicted_resumes_bit_identically(tmp_path, monkeypatch):
    """Hopper's early terminations in the frequent setting with HCB and the evicted feed (the delay line as
    long as the front is in the checkpoint): killed between two checkpoints and resumed, the run equals an
    uninterrupted one. Both under one torch thread: a run and its reference must share the thread count
    (``run_experiment`` and the CLI set one; ``Experiment`` alone keeps torch's default), or their matrix
    products round differently and the tables differ without any fault of the checkpoint."""
    spec = RunSpec("hopper", "frequent", "hcb", 1, "smoke", (("curiosity.feed", "evicted"), ("sac.hidden", (32, 32))))
    straight = Experiment(spec, ResultsStore(tmp_path / "a")).run(checkpoint_every=300, progress=False)
    kill_at(monkeypatch, spec, ResultsStore(tmp_path / "b"), 777, every=300)
    probe = Experiment(spec, ResultsStore(tmp_path / "b"))
    assert probe.load_checkpoint() and 600 <= probe.t < 777 and probe.loop.delay  # resumes mid-run, line full
    resumed = Experiment(spec, ResultsStore(tmp_path / "b")).run(checkpoint_every=300, progress=False)
    assert sorted(straight.tables) == sorted(resumed.tables)
    for name in straight.tables:
        pd.testing.assert_frame_equal(straight.table(name), resumed.table(name), check_exact=True)


@pytest.mark.slow
def test_metaworld_resumes_bit_identically_evaluations_included(tmp_path, monkeypatch):
    """Meta-World ignores reset(seed=...): every evaluation env draws its episodes' goal and object variations
    from its own generator, as does each task's training env. The checkpoint holds all of them, so a run
    killed in its second task and resumed equals an uninterrupted one, evaluation returns included."""
    pytest.importorskip("metaworld")
    spec = RunSpec("metaworld", "prolonged", "fifo", 1, "smoke", (("sac.hidden", (32, 32)),))
    straight = Experiment(spec, ResultsStore(tmp_path / "a")).run(checkpoint_every=500, progress=False)
    kill_at(monkeypatch, spec, ResultsStore(tmp_path / "b"), 700, every=500)
    probe = Experiment(spec, ResultsStore(tmp_path / "b"))
    assert probe.load_checkpoint() and probe.t == 600 and len(probe.state_dict()["eval_env_rngs"]) == 3
    resumed = Experiment(spec, ResultsStore(tmp_path / "b")).run(checkpoint_every=500, progress=False)
    for name in straight.tables:
        pd.testing.assert_frame_equal(straight.table(name), resumed.table(name), check_exact=True)


def test_new_checkpoint_holds_only_plain_data(tmp_path):
    exp = Experiment(tiny_spec("hcb"), ResultsStore(tmp_path))
    step_to(exp, 200)
    exp.save_checkpoint()
    assert torch.serialization.get_unsafe_globals_in_checkpoint(exp.checkpoint_path) == []
    fresh = Experiment(tiny_spec("hcb"), ResultsStore(tmp_path))
    assert fresh.load_checkpoint()
    same(run_state(exp), run_state(fresh))


def test_resuming_under_another_thread_count_warns_and_says_how_to_avoid_it(tmp_path, monkeypatch):
    """The checkpoint records each stretch's torch thread count; a resume under another count warns (its
    steps need not be bit-identical), one under the same count does not."""
    spec, store = tiny_spec("fifo"), ResultsStore(tmp_path)
    kill_at(monkeypatch, spec, store, 450, every=200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Experiment(spec, store).load_checkpoint()  # the same single thread: silent
    torch.set_num_threads(2)  # the autouse fixture restores one thread
    with pytest.warns(RuntimeWarning, match=r"with 1 torch thread\(s\) and resumes with 2.*set_num_threads\(1\)"):
        assert Experiment(spec, store).load_checkpoint()


# ---------------------------------------------------------------------------------- defect 2
def test_unwritable_results_path_fails_before_compute(tmp_path, monkeypatch):
    trained = []
    monkeypatch.setattr(Experiment, "_train", lambda self, *a: trained.append(1))
    plain = tmp_path / "a_file"
    plain.write_text("x")
    for bad, match in ((plain, "is not a directory"), (plain / "sub", "cannot be written"),
                       (Path("/sys/curiosity_replay_results"), "cannot be written")):
        with pytest.raises(ResultsPathError, match=match):
            run_experiment("pendulum", "prolonged", "fifo", 0, "smoke", results=bad, overrides=dict(TINY))
        with pytest.raises(ResultsPathError, match=match):
            jobs = make_jobs("pendulum", "prolonged", ["fifo"], [0], "smoke", bad, overrides=dict(TINY))
            from curiosity_replay.experiments.sweep import run_sweep

            run_sweep(jobs, workers=1, progress=False)
    assert not trained


def test_unwritable_results_path_cli_message(tmp_path):
    plain = tmp_path / "a_file"
    plain.write_text("x")
    out = subprocess.run([sys.executable, "-m", "curiosity_replay", "run", "--env", "pendulum", "--setting",
                          "prolonged", "--buffer", "fifo", "--seed", "0", "--profile", "smoke", "--results",
                          str(plain)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "is not a directory" in out.stderr and "Traceback" not in out.stderr


# ---------------------------------------------------------------------------------- defect 3
def _corrupt(kind: str, path: Path, exp: Experiment) -> None:
    exp.save_checkpoint()
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "random":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif kind == "wrong_run_id":
        state = exp.state_dict()
        state["run_id"] = "0" * 16
        from curiosity_replay.experiments.checkpoint import dumps

        path.write_bytes(dumps(state))
    elif kind == "nan_weights":
        state = exp.state_dict()
        state["agent"]["policy"]["weights.0"][0, 0, 0] = float("nan")
        from curiosity_replay.experiments.checkpoint import dumps

        path.write_bytes(dumps(state))


@pytest.mark.parametrize("kind", ["truncated", "empty", "random", "wrong_run_id", "nan_weights"])
def test_corrupt_checkpoint_is_moved_aside_and_the_run_restarts(tmp_path, capsys, kind):
    store = ResultsStore(tmp_path)
    exp = Experiment(tiny_spec("hrbts"), store)
    path = exp.checkpoint_path
    _corrupt(kind, path, exp)
    fresh = Experiment(tiny_spec("hrbts"), store)
    reference = run_state(Experiment(tiny_spec("hrbts"), ResultsStore(tmp_path / "other")))
    assert fresh.load_checkpoint() is False
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and ".corrupt-" in err[0] and "step 0" in err[0]
    assert not path.exists() and len(list(path.parent.glob("checkpoint.pt.corrupt-*"))) == 1
    state = run_state(fresh)
    # An env never reset draws its np_random from OS entropy when read; the first reset seeds it.
    state.pop("env_rngs"), reference.pop("env_rngs")
    same(state, reference)  # a restart from zero is a fresh run


def test_corrupt_checkpoint_then_the_run_completes(tmp_path):
    store = ResultsStore(tmp_path)
    spec = tiny_spec("fifo")
    path = Experiment(spec, store).checkpoint_path
    path.parent.mkdir(parents=True)
    path.write_bytes(b"\x00garbage")
    stored = Experiment(spec, store).run(progress=False)
    assert store.is_complete(stored.run_id)
    assert not list((tmp_path / ".checkpoints").glob("*.lock"))


# ---------------------------------------------------------------------------------- defect 4
def _live_foreign_process():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    stat = Path(f"/proc/{proc.pid}/stat")
    start = stat.read_text().rsplit(")", 1)[-1].split()[19] if stat.exists() else None
    return proc, start


def _write_lock(path: Path, pid: int, start, host: str | None = None) -> None:
    import json

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"pid": pid, "host": host or platform.node(), "start": start, "time": time.time()}))


def test_two_sweeps_one_results_folder_the_second_skips_then_waits(tmp_path, monkeypatch):
    store = ResultsStore(tmp_path)
    spec = tiny_spec("fifo")
    lock = store.root / ".checkpoints" / f"{spec.run_id()}.lock"
    proc, start = _live_foreign_process()
    try:
        _write_lock(lock, proc.pid, start)
        job = Job("pendulum", "prolonged", "fifo", 0, "smoke", str(tmp_path), None, TINY)
        summary = run_job(job, on_locked="skip")
        assert summary["locked"] is True  # not trained, not crashed: the sweep comes back to it later
        with pytest.raises(RunLockedError, match="held by pid"):
            Experiment(spec, store).run(progress=False, on_locked="skip")
        # "wait": blocks while the other process lives, then proceeds (here: it dies without finishing).
        monkeypatch.setattr(RunLock, "__init__", _fast_poll(RunLock.__init__))
        proc.kill()
        proc.wait()
        stored = run_job(job, on_locked="wait")
        assert store.is_complete(stored["run_id"])
    finally:
        proc.kill()
    assert not lock.exists() and not (store.root / ".checkpoints" / spec.run_id()).exists()


def _fast_poll(init):
    def wrapped(self, path, on_locked="wait", poll_s=1.0):
        init(self, path, on_locked=on_locked, poll_s=0.05)
    return wrapped


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    path = tmp_path / "x.lock"
    _write_lock(path, proc.pid, None)
    with RunLock(path, on_locked="skip"):
        assert RunLock(path).holder()["pid"] == os.getpid()
    assert not path.exists()


def test_lock_of_another_host_is_respected(tmp_path):
    path = tmp_path / "x.lock"
    _write_lock(path, 1, None, host="some-other-host")
    with pytest.raises(RunLockedError, match="some-other-host"):
        RunLock(path, on_locked="skip").acquire()


def test_sweep_buffers_listed_twice_yield_one_job(tmp_path):
    assert parse_buffers("fifo,fifo") == ["fifo"]
    jobs = make_jobs("pendulum", "prolonged", ["fifo", "fifo"], [0, 0], "smoke", tmp_path)
    assert len(jobs) == 1


@pytest.mark.slow
def test_two_concurrent_sweep_processes_train_each_run_once(tmp_path):
    command = sweep_command(tmp_path, ["fifo", "mtr"], dict(TINY))
    procs = [subprocess.Popen(command, env=SWEEP_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert out.strip() == "2"
    store = ResultsStore(tmp_path)
    assert len(store.index()) == 2
    assert not list((tmp_path / ".checkpoints").iterdir())


# ---------------------------------------------------------------------------------- defect 5
BUFFER_KW = dict(capacity=60, obs_dim=3, act_dim=1, seed=0, n=10, k=5, m=1.5)


def filled(name: str):
    buf = make_buffer(name, **BUFFER_KW)
    cur = (lambda i: (np.sin(i / 7.0) + 1.5) * (1 + (i > 80))) if buf.needs_curiosity else None
    push_stream(buf, 0, 150, task_of=lambda i: (i > 80).astype(np.int64), curiosity=cur)
    return buf


def _tamper(name: str, state: dict, how: str) -> None:
    if how == "policy_empty":
        state["policy"] = {}
    elif how == "storage_nan":
        state["storage"]["rows"][:] = np.nan
    elif how == "fifo_size_huge":
        if name == "fifo":
            state["policy"]["size"] = 1_000_000
        elif name == "mtr":
            state["policy"]["parts"][1]["size"] = 1_000_000
        else:
            state["policy"]["front"]["size"] = 1_000_000
    elif how == "free_twice":
        state["storage"]["free"] = np.array([0, 0], np.int64)
    elif how == "arrival_shape":
        state["arrival"] = state["arrival"][:-1]
    elif how == "n_added_str":
        state["n_added"] = "150"
    elif how == "rng_bad":
        state["rng"] = {"bit_generator": "PCG64", "state": "x"}


@pytest.mark.parametrize("name", ["fifo", "hrb", "mtr", "hrbts", "hcb", "hcb_ts", "oracle"])
@pytest.mark.parametrize("how", ["policy_empty", "storage_nan", "fifo_size_huge", "free_twice", "arrival_shape",
                                 "n_added_str", "rng_bad"])
def test_tampered_state_leaves_the_buffer_untouched(name, how):
    buf, other = filled(name), filled(name)
    push_stream(other, 150, 170, task_of=lambda i: np.ones(len(i), np.int64),
                curiosity=(lambda i: np.full(len(i), 2.0)) if other.needs_curiosity else None)
    before = copy.deepcopy(buf.state_dict())
    state = copy.deepcopy(other.state_dict())
    _tamper(name, state, how)
    if name == "fifo" and how == "free_twice":
        pytest.skip("the FIFO ring writes slots directly; its storage free list is not used")
    with pytest.raises(ValueError):
        buf.load_state_dict(state)
    same(before, buf.state_dict())


def test_tampered_task_separated_heap_is_refused():
    buf, other = filled("hrbts"), filled("hrbts")
    before = copy.deepcopy(buf.state_dict())
    for key, value in (("keys", np.nan), ("slots", 10_000)):
        state = copy.deepcopy(other.state_dict())
        state["policy"]["long"]["subs"][0][key][0] = value
        with pytest.raises(ValueError):
            buf.load_state_dict(state)
    state = copy.deepcopy(other.state_dict())
    state["policy"]["long"]["cap"] = 3
    with pytest.raises(ValueError, match="cap"):
        buf.load_state_dict(state)
    same(before, buf.state_dict())


@pytest.mark.parametrize("key, value", [("mu", float("nan")), ("K", "x"), ("m2", float("inf")), ("pos", 99),
                                        ("nzero", -1), ("window", np.full(10, np.nan)), ("t", 2.5)])
def test_tampered_detector_state_leaves_the_detector_untouched(key, value):
    det, other = SNRDetector(10, 5, 1.5, record_trace=True), SNRDetector(10, 5, 1.5, record_trace=True)
    for i in range(40):
        det.update(1.0 + 0.1 * (i % 3))
        other.update(2.0 + 0.3 * (i % 5))
    before = det.state_dict()
    state = other.state_dict()
    state[key] = value
    with pytest.raises(ValueError):
        det.load_state_dict(state)
    same(before, det.state_dict())


def _batch(rng, n=32, obs_dim=3, act_dim=1):
    return Batch(rng.standard_normal((n, obs_dim)).astype(np.float32),
                 rng.uniform(-1, 1, (n, act_dim)).astype(np.float32), rng.standard_normal(n).astype(np.float32),
                 rng.standard_normal((n, obs_dim)).astype(np.float32), rng.random(n) < 0.1)


@pytest.mark.parametrize("how", ["nan_weight", "wrong_shape", "missing", "steps_differ"])
def test_tampered_sac_state_leaves_the_learner_untouched(how):
    from curiosity_replay.algos.sac import SACConfig

    cfg = SACConfig(hidden=(16, 16))
    sac, other = SAC(3, 1, cfg, seed=0), SAC(3, 1, cfg, seed=1)
    other.update(_batch(np.random.default_rng(0)))
    before = sac.state_dict()
    state = other.state_dict()
    if how == "nan_weight":
        state["critic"]["weights.1"][0, 0, 0] = float("nan")
    elif how == "wrong_shape":
        state["critic_target"]["weights.2"] = torch.zeros(2, 16, 2)
    elif how == "missing":
        del state["alpha_opt"]
    else:
        state["critic_opt"]["steps"][3] = torch.tensor(7.0)
    with pytest.raises(ValueError):
        sac.load_state_dict(state)
    same(before, sac.state_dict())


@pytest.mark.parametrize("how", ["fifo_nan", "fifo_size", "rng"])
def test_tampered_curiosity_state_leaves_the_ensemble_untouched(how):
    kw = dict(members=2, fifo_capacity=20, batch_size=8, hidden=(8,))
    ens, other = CuriosityEnsemble(3, 1, seed=0, **kw), CuriosityEnsemble(3, 1, seed=1, **kw)
    rng = np.random.default_rng(0)
    other.push(rng.standard_normal((5, 3)), rng.standard_normal((5, 1)), rng.standard_normal(5),
               rng.standard_normal((5, 3)))
    before = ens.state_dict()
    state = other.state_dict()
    if how == "fifo_nan":
        state["fifo"]["obs"][0, 0] = np.nan
    elif how == "fifo_size":
        state["fifo"]["size"] = 21
    else:
        state["rng"] = {"bit_generator": "MT19937"}
    with pytest.raises(ValueError):
        ens.load_state_dict(state)
    same(before, ens.state_dict())


# ---------------------------------------------------------------------------------- defect 6
def test_corrupt_run_json_is_reported_not_treated_as_missing(tmp_path):
    from curiosity_paper.context import open_artifact

    shipped, local = tmp_path / "shipped", tmp_path / "local"
    ctx = open_artifact("t", env="pendulum", setting="prolonged", profile="smoke", seeds="0", buffers="fifo",
                        figures=tmp_path / "fig", results=local, shipped=shipped)
    rid = RunSpec("pendulum", "prolonged", "fifo", 0, "smoke").run_id()
    store = ResultsStore(shipped)
    store.save(rid, {"env": "pendulum"}, {"eval": pd.DataFrame({"step": [0]})})
    (shipped / rid / "run.json").write_text("{damaged")
    with pytest.raises(CorruptResultsError, match=f"{shipped / rid / 'run.json'}"):
        store.is_complete(rid)
    with pytest.raises(CorruptResultsError, match="run.json"):
        ctx.ensure_runs(missing="skip", progress=False)
    with pytest.raises(CorruptResultsError, match="run.json"):
        store.runs()


# ---------------------------------------------------------------------------------- defect 7
def test_sac_rejects_nan_observations_and_batches():
    from curiosity_replay.algos.sac import SACConfig

    sac = SAC(3, 1, SACConfig(hidden=(16, 16)), seed=0)
    with pytest.raises(ValueError, match="obs holds NaN"):
        sac.act(np.array([0.0, np.nan, 1.0], np.float32))
    with pytest.raises(ValueError, match="NaN"):
        sac.act(np.array([[0.0, 1.0, np.inf]], np.float32), deterministic=True)
    before = sac.state_dict()
    batch = _batch(np.random.default_rng(0))
    for field in ("obs", "action", "reward", "next_obs"):
        bad = copy.deepcopy(batch)
        getattr(bad, field).flat[0] = np.nan
        with pytest.raises(ValueError, match=f"batch.{field} holds NaN"):
            sac.update(bad)
    same(before, sac.state_dict())
    sac.update(batch)  # a finite batch still trains


# ---------------------------------------------------------------------------------- defect 8
@pytest.mark.parametrize("text, match", [("0-99999999999", "above the largest seed"),
                                         ("0-100000", "more than 10000 seeds"),
                                         ("0-5000,6000-12000", "more than 10000 seeds"),
                                         ("9" * 40, "bad seed spec")])
def test_huge_seed_ranges_fail_fast_with_a_clear_message(text, match):
    start = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        parse_seeds(text)
    assert time.perf_counter() - start < 1.0
    assert len(parse_seeds("0-9999")) == 10_000


def test_buffers_all_combined_with_a_name_gives_a_clear_message():
    with pytest.raises(ValueError, match="'all' stands for the paper's five buffers .* cannot be combined"):
        parse_buffers("all,fifo")


def test_many_seeds_are_checked_quickly(tmp_path):
    from curiosity_replay.experiments.sweep import job_run_id

    jobs = make_jobs("pendulum", "prolonged", ["fifo", "hrb"], parse_seeds("0-2999"), "smoke", tmp_path)
    start = time.perf_counter()
    ids = [job_run_id(j) for j in jobs]
    assert time.perf_counter() - start < 10
    assert ids[:3] == [j.spec().run_id() for j in jobs[:3]]  # the same ids as the per-run computation


def test_reproduce_workers_zero_is_checked_up_front(monkeypatch, capsys):
    import papermill

    from curiosity_paper import reproduce_cli

    monkeypatch.setattr(papermill, "execute_notebook", lambda *a, **k: pytest.fail("a notebook ran"))
    with pytest.raises(SystemExit) as exc:
        reproduce_cli.main(["--only", "fig5", "--workers", "0"])
    assert exc.value.code == 2
    assert "workers must be an integer >= 1" in capsys.readouterr().err


def test_result_and_figure_files_are_not_private(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "a.json", b"{}")
        atomic_write_parquet(tmp_path / "a.parquet", pd.DataFrame({"x": [1]}))
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from curiosity_paper.plots import save_figure

        paths = save_figure(plt.figure(), tmp_path / "fig", "f", {"x": 1})
        for path in [tmp_path / "a.json", tmp_path / "a.parquet", *paths.values()]:
            assert (path.stat().st_mode & 0o777) == 0o644, path
    finally:
        os.umask(old)


def test_no_empty_checkpoint_folder_is_left_behind(tmp_path):
    store = ResultsStore(tmp_path)
    stored = Experiment(tiny_spec("fifo"), store).run(checkpoint_every=200, progress=False)
    assert store.is_complete(stored.run_id)
    assert not list((tmp_path / ".checkpoints").iterdir())
    assert run_id(stored.meta["config"], "fifo", 0) == stored.run_id


def test_a_run_draws_nothing_from_torchs_global_generator(tmp_path):
    """The runner seeds torch's global generator (SPEC §3.12) for torch code outside the library; the library
    itself owns its generators, so warm-up, SAC and curiosity updates and evaluations leave it as seeded."""
    exp = Experiment(tiny_spec("hcb"), ResultsStore(tmp_path))
    seeded = torch.get_rng_state().clone()
    step_to(exp, 200)  # past warm-up (100) and the first batch (64), with evaluations every 40 steps
    assert exp.n_updates > 0 and len(exp.logs.eval) > 0
    assert torch.equal(torch.get_rng_state(), seeded)
