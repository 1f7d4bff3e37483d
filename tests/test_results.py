"""The results store: stable ids, atomic writes, corruption detection, tidy loading, no overwrites."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curiosity_replay.experiments import results
from curiosity_replay.experiments.cli import main
from curiosity_replay.experiments.results import CorruptResultsError, ResultsStore, provenance, run_id

CONFIG = {"env": "pendulum", "setting": "prolonged", "total_steps": 150_000, "detector": {"n": 600, "k": 8000}}


def meta(buffer="hrb", seed=0):
    return {"env": "pendulum", "setting": "prolonged", "buffer": buffer, "seed": seed, "profile": "smoke",
            "config_hash": "abc", "wall_time_s": 1.5, "config": CONFIG}


def eval_table(seed):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"step": np.repeat([0, 2000], 3), "eval_task": [0, 1, 2] * 2,
                         "return_mean": rng.normal(-800, 50, 6)})


def test_run_id_is_stable_across_processes_and_sensitive_to_every_part():
    rid = run_id(CONFIG, "hrb", 0)
    code = ("from curiosity_replay.experiments.results import run_id; "
            f"print(run_id({CONFIG!r}, 'hrb', 0))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert rid == other and len(rid) == 16
    assert run_id(dict(reversed(list(CONFIG.items()))), "hrb", 0) == rid  # key order does not matter
    assert run_id(CONFIG, "hrb", 1) != rid
    assert run_id(CONFIG, "fifo", 0) != rid
    assert run_id({**CONFIG, "total_steps": 150_001}, "hrb", 0) != rid


def test_save_load_and_tidy_frames(tmp_path):
    store = ResultsStore(tmp_path)
    for buffer in ("hrb", "fifo"):
        for seed in (0, 1):
            rid = run_id(CONFIG, buffer, seed)
            store.save(rid, meta(buffer, seed), {"eval": eval_table(seed)})
    index = store.index()
    assert len(index) == 4 and set(index["buffer"]) == {"hrb", "fifo"}
    frame = store.load_table("eval", buffer="hrb")
    assert len(frame) == 12 and list(frame.columns[:6]) == ["run_id", "env", "setting", "buffer", "seed", "profile"]
    pd.testing.assert_frame_equal(frame[frame.seed == 1].drop(columns=frame.columns[:6]).reset_index(drop=True),
                                  eval_table(1))
    run = store.load(run_id(CONFIG, "fifo", 0))
    assert run.meta["files"]["eval"]["rows"] == 6 and run.meta["config"] == CONFIG


def test_results_are_never_overwritten(tmp_path):
    store = ResultsStore(tmp_path)
    rid = run_id(CONFIG, "hrb", 0)
    store.save(rid, meta(), {"eval": eval_table(0)})
    with pytest.raises(FileExistsError, match="already exist"):
        store.save(rid, meta(), {"eval": eval_table(1)})
    pd.testing.assert_frame_equal(store.load(rid).table("eval"), eval_table(0))


def test_corrupt_and_partial_results_are_reported(tmp_path):
    store = ResultsStore(tmp_path)
    rid = run_id(CONFIG, "hrb", 0)
    run = store.save(rid, meta(), {"eval": eval_table(0)})
    table = run.path / "eval.parquet"
    table.write_bytes(table.read_bytes()[:-10])  # truncated
    with pytest.raises(CorruptResultsError, match="missing or corrupt"):
        store.load(rid).table("eval")
    (run.path / "run.json").write_text("{not json")
    with pytest.raises(CorruptResultsError, match="not valid JSON"):
        store.load(rid)
    # A damaged sidecar is reported, not mistaken for a missing run (issue 15).
    with pytest.raises(CorruptResultsError, match="not valid JSON"):
        store.is_complete(rid)
    with pytest.raises(CorruptResultsError, match="not valid JSON"):
        store.index()
    import shutil

    shutil.rmtree(run.path)
    # A directory with tables but no sidecar is an unfinished run, not a result.
    partial = tmp_path / run_id(CONFIG, "fifo", 0)
    partial.mkdir()
    (partial / "eval.parquet").write_bytes(b"garbage")
    assert store.runs() == [] or all(r.run_id != partial.name for r in store.runs())
    with pytest.raises(KeyError, match="has no table"):
        store.save(run_id(CONFIG, "mtr", 0), meta("mtr"), {"eval": eval_table(0)}).table("composition")


def test_sidecar_of_another_run_is_refused(tmp_path):
    store = ResultsStore(tmp_path)
    a, b = run_id(CONFIG, "hrb", 0), run_id(CONFIG, "hrb", 1)
    store.save(a, meta(), {"eval": eval_table(0)})
    (tmp_path / b).mkdir()
    (tmp_path / b / "run.json").write_text((tmp_path / a / "run.json").read_text())
    with pytest.raises(CorruptResultsError, match=f"does not describe run {b}"):
        store.load(b)


def test_unknown_filter(tmp_path):
    with pytest.raises(ValueError, match="unknown filter 'colour'"):
        ResultsStore(tmp_path).index(colour="red")


def test_provenance_names_versions_and_commit():
    prov = provenance()
    assert prov["packages"]["numpy"] == np.__version__
    assert prov["git_commit"]
    json.dumps(prov)


def test_git_commit_is_dirty_for_code_changes_only(tmp_path):
    """Outputs the pipeline writes (figures, shipped results, the report) do not make a commit +dirty."""
    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "figures").mkdir()
    (tmp_path / "paper" / "results").mkdir(parents=True)
    for name in ("code.py", "figures/fig.csv", "paper/results/run.json", "paper/REPRODUCTION.md"):
        (tmp_path / name).write_text("0\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    head = results.git_commit(tmp_path)
    assert len(head) == 40 and not head.endswith("+dirty")
    for name in ("figures/fig.csv", "paper/results/run.json", "paper/REPRODUCTION.md"):
        (tmp_path / name).write_text("1\n")
    assert results.git_commit(tmp_path) == head
    (tmp_path / "code.py").write_text("1\n")
    assert results.git_commit(tmp_path) == head + "+dirty"


# ------------------------------------------------------------------------------------ compaction
def trace_table(rows=3000):
    """A detector-like trace: step counters, float signals with a NaN warm-up, a flag and a string."""
    rng = np.random.default_rng(3)
    value = rng.exponential(1.0, rows)
    mean = pd.Series(value).rolling(600).mean().to_numpy()
    return pd.DataFrame({"step": np.arange(rows), "env_time": np.arange(rows) + 1000, "value": value,
                         "mean": mean, "boundary": rng.random(rows) < 0.01,
                         "part": ["fifo", "sub0", "sub1"] * (rows // 3)})


def old_format_run(tmp_path):
    """A finished run whose tables are stored as the code before compaction wrote them (zstd only)."""
    store = ResultsStore(tmp_path)
    rid = run_id(CONFIG, "hrbts", 0)
    run = store.save(rid, meta("hrbts"), {"eval": eval_table(0), "detector": trace_table()})
    sidecar = json.loads((run.path / "run.json").read_text())
    for name in run.tables:
        target = run.path / f"{name}.parquet"
        run.table(name).to_parquet(target, index=False, compression="zstd")
        sidecar["files"][name]["sha256"] = results._sha256(target)
    (run.path / "run.json").write_text(json.dumps(sidecar))
    return store, rid


def test_new_tables_are_stored_compact_and_read_back_bit_for_bit(tmp_path):
    store = ResultsStore(tmp_path)
    rid = run_id(CONFIG, "hrbts", 0)
    frame = trace_table()
    run = store.save(rid, meta("hrbts"), {"detector": frame})
    back = run.table("detector")
    assert results.is_compact(run.path / "detector.parquet", frame)
    assert back.equals(frame) and list(back.dtypes) == list(frame.dtypes)
    assert (back["mean"].to_numpy().view("u8") == frame["mean"].to_numpy().view("u8")).all()  # NaNs included
    assert results.compact_run(run.path).rewritten is False


def test_compact_rewrites_old_tables_losslessly_and_once(tmp_path):
    store, rid = old_format_run(tmp_path)
    path = store.run_dir(rid)
    before = {name: store.load(rid).table(name) for name in store.load(rid).tables}
    assert not results.is_compact(path / "detector.parquet", before["detector"])
    done = results.compact_run(path)
    assert done.rewritten and done.run_id == rid and done.bytes_after < done.bytes_before
    run = store.load(rid)  # the sidecar's new hashes verify
    for name, frame in before.items():
        assert run.table(name).equals(frame)
        assert results.is_compact(path / f"{name}.parquet", frame)
    assert run.meta["files"]["detector"]["rows"] == len(before["detector"]) and "compacted" in run.meta
    assert not list(path.glob(".*")) and results.compact_run(path).rewritten is False


def test_an_interrupted_compaction_is_finished_by_the_next(tmp_path, monkeypatch):
    store, rid = old_format_run(tmp_path)
    path = store.run_dir(rid)
    real_replace, calls = results.os.replace, []

    def crash_after_first_table(src, dst):
        calls.append(dst)
        if len(calls) == 3:  # the journal's atomic write, one table, then the crash
            raise KeyboardInterrupt
        real_replace(src, dst)

    monkeypatch.setattr(results.os, "replace", crash_after_first_table)
    with pytest.raises(KeyboardInterrupt):
        results.compact_run(path)
    monkeypatch.setattr(results.os, "replace", real_replace)
    assert (path / results.COMPACTING).is_file()
    with pytest.raises(CorruptResultsError):  # the old sidecar no longer describes the moved table
        store.load(rid).table(Path(calls[1]).stem)
    assert results.compact_run(path).rewritten is False  # finished from the journal; nothing left to do
    run = store.load(rid)
    assert run.table("eval").equals(eval_table(0)) and run.table("detector").equals(trace_table())
    assert not (path / results.COMPACTING).exists() and not list(path.glob(".*.compact"))


def test_compact_refuses_a_corrupt_table_and_changes_nothing(tmp_path):
    store, rid = old_format_run(tmp_path)
    path = store.run_dir(rid)
    (path / "detector.parquet").write_bytes(b"not parquet")
    sidecar = (path / "run.json").read_bytes()
    with pytest.raises(CorruptResultsError, match="detector.parquet"):
        results.compact_run(path)
    assert (path / "run.json").read_bytes() == sidecar and not (path / results.COMPACTING).exists()
    with pytest.raises(FileNotFoundError, match="no finished run"):
        results.compact_run(tmp_path / "nothing-here")


def test_compact_refuses_a_sidecar_of_another_run(tmp_path):
    store, rid = old_format_run(tmp_path)
    moved = tmp_path / "0123456789abcdef"
    store.run_dir(rid).rename(moved)  # a run copied under the wrong name
    sidecar = (moved / "run.json").read_bytes()
    with pytest.raises(CorruptResultsError, match="does not describe run 0123456789abcdef"):
        results.compact_run(moved)
    assert (moved / "run.json").read_bytes() == sidecar and not list(moved.glob(".*"))


def test_compact_command_reports_every_run(tmp_path, capsys):
    store, rid = old_format_run(tmp_path)
    assert main(["compact", "--results", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"{rid}:" in out and "(rewritten)" in out and "1 runs in" in out
    assert main(["compact", "--results", str(tmp_path), rid]) == 0
    assert "(already compact)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["compact", "--results", str(tmp_path), "0000000000000000"])
    assert "no finished run" in capsys.readouterr().err
