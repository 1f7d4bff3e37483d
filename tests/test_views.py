"""Figure-family helpers (views) and the report's verdict rule: closed-form expectations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curiosity_paper import report, verdicts, views
from curiosity_replay.experiments.config import hyperparameter_table, load_config


def test_handover_states_show_the_exact_hrbts_hand_over():
    cfg = load_config("pendulum", "prolonged", "quick")  # N = 6000, C_f = 300, C_r = 5700
    states, data = views.handover_states(cfg, seed=0)
    sizes = [{p: n for p, c in st["parts"].items() if (n := sum(c.values()))} for st in states]
    assert sizes[0] == {"fifo": 300, "sub0": 1900, "sub1": 1900, "sub2": 1900}
    # The 4th boundary: each old sub-reservoir keeps C_r // 4 = 1425 and hands 475 to the residual;
    # the boundary's own transition takes one residual slot for the new sub-reservoir.
    assert sizes[1] == {"fifo": 300, "sub0": 1425, "sub1": 1425, "sub2": 1425, "sub3": 1, "residual": 1424}
    assert sizes[-1] == {"fifo": 300, "sub0": 1425, "sub1": 1425, "sub2": 1425, "sub3": 1425}
    assert all(sum(s.values()) == 6000 for s in sizes[1:])
    assert set(data.columns) == {"state", "step", "part", "task", "count"}


def test_burst_lines_mark_each_task_window_of_the_frequent_schedule():
    cfg = load_config("pendulum", "frequent")  # Table 4: l = 1.0 bursts at [32275, 37275), ...
    lines = views.burst_lines(cfg)
    assert lines[0][:2] == [(32275, "green"), (37275, "red")]
    assert (56602, "green") in lines[2] and (61602, "red") in lines[2]
    assert all(colour in ("green", "red") for panel in lines.values() for _, colour in panel)


def test_scaled_snapshot_times_and_detection_window_follow_the_profile():
    cfg = load_config("pendulum", "prolonged", "quick")
    assert views.scaled_snapshot_times(cfg, [20000, 120000, 150000]) == [6000, 36000, 45000]
    assert views.scaled_detection_window(cfg) == 3000
    with pytest.raises(ValueError, match="take snapshots at"):
        views.scaled_snapshot_times(cfg, [12345])


def test_check_panels_and_detector_buffers_name_what_is_allowed():
    assert views.check_panels([], ["a", "b", "c"]) == [0, 1, 2]
    assert views.check_panels([1], ["a", "b", "c"]) == [1]
    with pytest.raises(ValueError, match=r"0 \(a\), 1 \(b\), 2 \(c\)"):
        views.check_panels([0, 0], ["a", "b", "c"])
    with pytest.raises(ValueError, match="no detector trace"):
        views.check_detector_buffers(["hrb"])


def test_synthetic_composition_matches_the_spec_reference_shares():
    cfg = load_config("pendulum", "prolonged")  # SPEC §6: N = 20 000 on the Table 2 stream
    hrb = views.synthetic_composition(cfg, "hrb", seed=0)
    at_t = hrb[hrb["step"] == 150_000].set_index("task")["share"]
    assert np.allclose(at_t.to_numpy(), [0.134, 0.671, 0.195], atol=0.01)
    oracle = views.synthetic_composition(cfg, "oracle", seed=0)
    assert np.allclose(oracle[oracle["step"] == 150_000]["share"], 1 / 3, atol=1e-3)
    with pytest.raises(ValueError, match="depends on the learner"):
        views.synthetic_composition(cfg, "hcb")


def test_beside_paper_and_markdown_put_the_paper_number_on_the_same_row():
    ours = pd.DataFrame({"phase": [2], "phase_task": [2], "eval_task": [1], "buffer": ["hrbts"], "mean": [-400.0],
                         "std": [10.0], "n_seeds": [3]})
    table = views.beside_paper(ours, views.read_reported("table5_pendulum_prolonged.csv"))
    assert table.loc[0, "paper_mean"] == -368.8 and table.loc[0, "paper_std"] == 205.0
    md = views.phase_table_markdown(table, ["l = 1.0", "l = 1.4", "l = 1.8"], "t")
    assert "-400.0 ± 10.0<br>paper -368.8 ± 205.0" in md
    one_seed = views.phase_table_markdown(table.assign(n_seeds=1, std=0.0), ["l = 1.0", "l = 1.4", "l = 1.8"], "t")
    assert "| -400.0<br>paper -368.8 ± 205.0 |" in one_seed  # one seed has no spread to print
    with pytest.raises(ValueError, match="allowed: table5"):
        views.read_reported("table1.csv")


def test_hyperparameter_table_marks_the_printed_rows():
    rows = hyperparameter_table("table2_prolonged.toml")
    pend = rows[rows["section"] == "pendulum"].set_index("row")
    assert pend.loc["total_buffer_size", "value"] == "20000" and pend.loc["total_buffer_size", "printed"]
    assert pend.loc["n_k_m", "value"] == "[600, 8000, 1.5]"
    assert not pend.loc["sac_lr", "printed"]  # below the "Not printed in the paper" marker
    md = views.hyperparameter_markdown(rows, "Table 2")
    assert "| total_buffer_size | 20000 | 50000 | 100000 |" in md
    with pytest.raises(ValueError, match="allowed: metaworld_prolonged.toml"):
        hyperparameter_table("table9.toml")


@pytest.mark.parametrize(("stats", "higher", "verdict"), [
    ({"hrbts": (0.9, 0.85, 0.95), "hrb": (0.7, 0.6, 0.8)}, True, verdicts.HOLDS),
    ({"hrbts": (0.9, 0.75, 0.95), "hrb": (0.7, 0.6, 0.8)}, True, verdicts.UNCLEAR),
    ({"hrbts": (0.5, 0.45, 0.55), "hrb": (0.7, 0.6, 0.8)}, True, verdicts.FAILS),
    ({"hrbts": (0.5, 0.45, 0.65), "hrb": (0.7, 0.6, 0.8)}, True, verdicts.UNCLEAR),
    ({"hrbts": (10.0, 9.0, 11.0), "hrb": (20.0, 15.0, 25.0)}, False, verdicts.HOLDS),
    ({"hrb": (20.0, 15.0, 25.0)}, True, verdicts.NOT_RUN),
])
def test_verdict_needs_the_order_and_separated_intervals(stats, higher, verdict):
    assert verdicts.best_is_separated(stats, "hrbts", higher=higher) == verdict


def _sine_runs(hrbts_seeds, fifo_seeds, detections, returns=None):
    """A SettingRuns of synthetic sine runs: every buffer returns -500 except FIFO (-400), or what
    ``returns`` maps it to (the same on every seed); ``detections`` maps an HRBTS seed to its number of
    detected boundaries."""
    returns = {"fifo": -400.0, **(returns or {})}
    index = pd.DataFrame([{"buffer": b, "seed": s, "run_id": f"{b}{s}"}
                          for b in verdicts.PAPER_BUFFERS for s in (hrbts_seeds if b != "fifo" else fifo_seeds)])
    evals = pd.DataFrame([{"buffer": r.buffer, "seed": r.seed, "run_id": r.run_id, "eval_task": task, "step": step,
                           "episode": 0, "return": returns.get(r.buffer, -500.0)}
                          for r in index.itertuples() for task in range(3) for step in (0, 10, 20, 30)])
    bounds = pd.DataFrame([{"buffer": "hrbts", "seed": s, "run_id": f"hrbts{s}", "step": 100 * (i + 1)}
                           for s, n in detections.items() for i in range(n)])
    return report.SettingRuns(None, index, evals, pd.DataFrame(), bounds)  # type: ignore[arg-type]


@pytest.mark.parametrize(("hrbts_seeds", "detections", "verdict"), [
    ((0, 1), {0: 1, 1: 2}, verdicts.FAILS),      # detections on every seed: the first half fails
    ((0, 1), {0: 1}, verdicts.FAILS),            # issue 12: any boundary on any seed refutes "detects none"
    ((0,), {0: 3}, verdicts.FAILS),              # a count: one seed suffices to refute it
    ((0, 1), {}, verdicts.HOLDS),                # no detections and FIFO ahead: the claim holds
    ((0,), {}, verdicts.UNCLEAR),                # no detection on one seed is not yet evidence
])
def test_sine_claim_counts_detections_per_seed(hrbts_seeds, detections, verdict):
    runs = _sine_runs(hrbts_seeds, (0, 1), detections)
    claim = report.claim_f(runs)
    text = " ".join(claim.evidence)
    per_seed = ", ".join(f"seed {s}: {detections.get(s, 0)}" for s in hrbts_seeds)
    assert f"per seed: {per_seed} " in text
    assert claim.count_based == (verdict == verdicts.FAILS)  # a refuting count is exempt from the seed gate
    assert claim.verdict == verdict
    assert "| HRBTS | does not beat | does not beat |" in text  # FIFO is ahead, MTR level


def test_sine_claim_says_which_curiosity_buffer_beats_fifo_and_mtr():
    runs = _sine_runs((0, 1), (0, 1), {}, returns={"hcb": -300.0})
    claim = report.claim_f(runs)
    assert claim.verdict == verdicts.FAILS and "| HCB | beats | beats |" in " ".join(claim.evidence)
    runs = _sine_runs((0, 1), (0, 1), {}, returns={"hcb": -450.0})  # above MTR (-500) only: still fails
    claim = report.claim_f(runs)
    assert claim.verdict == verdicts.FAILS and "| HCB | does not beat | beats |" in " ".join(claim.evidence)


class _TraceContext:
    """The part of an ArtifactContext that :func:`verdicts.detector_replay` reads: the config and the
    HRBTS detector tables."""

    def __init__(self, cfg, traces):
        self.config = cfg
        self._traces = traces

    def table(self, name, buffers=None):
        assert name == "detector" and buffers == ["hrbts"]
        return self._traces


def _streaming_trace(signal, cfg, seed, tamper=False):
    """The detector table a run records: the streaming detector's trace over ``signal``."""
    from curiosity_replay.algos.detector import SNRDetector

    d = cfg.detector
    det = SNRDetector(d.n, d.k, d.m, record_trace=True)
    for v in signal:
        det.update(float(v))
    tr = pd.DataFrame(det.trace())
    if tamper:  # a recorded boundary the rule does not give
        tr.loc[len(tr) - 1, "boundary"] = True
    tr["env_time"] = tr["index"] + 300
    tr["seed"], tr["buffer"] = seed, "hrbts"
    return tr


def test_sine_detection_checks_replay_the_recorded_stream():
    cfg = load_config("pendulum", "sine", "quick")
    rng = np.random.default_rng(0)
    signal = 0.01 * rng.random(6000)
    signal[4000] = 30.0  # a spike after 3400 quiet values: > k = 2400 here, < the paper's k = 8000
    traces = pd.concat([_streaming_trace(signal, cfg, 0), _streaming_trace(signal[:3000], cfg, 1)])
    runs = report.SettingRuns(_TraceContext(cfg, traces), pd.DataFrame(), pd.DataFrame(), pd.DataFrame(),
                              pd.DataFrame())
    text = "\n".join(verdicts.detector_replay(runs))
    assert "finds exactly the recorded boundaries" in text
    assert f"| 0 | 4000 | {cfg.schedule.value(4300):.2f} | 3400 |" in text
    assert text.splitlines()[-2].endswith("| 4000 | none |")  # the paper's k does not fire on it
    last = text.splitlines()[-1]  # seed 1 never fires: the row says where its window's σ came closest
    assert last.startswith("| 1 | none (largest σ: ") and last.endswith("| none | none |")

    tampered = pd.concat([_streaming_trace(signal, cfg, 0, tamper=True)])
    runs = report.SettingRuns(_TraceContext(cfg, tampered), *[pd.DataFrame()] * 4)
    assert "does NOT reproduce" in "\n".join(verdicts.detector_replay(runs))


# ------------------------------------------------------------------- curve figures from shipped runs
SHIPPED_FIGURES = Path(__file__).resolve().parents[1] / "figures"


def _band_at(ax, gid: str) -> dict[float, tuple[float, float]]:
    """{step: (low, high)} of the band polygon ``gid`` of ``ax``, read from its vertices."""
    (poly,) = [c for c in ax.collections if c.get_gid() == gid]
    verts = poly.get_paths()[0].vertices
    return {float(x): (float(verts[verts[:, 0] == x, 1].min()), float(verts[verts[:, 0] == x, 1].max()))
            for x in np.unique(verts[:, 0])}


def _assert_csv_is_drawn(csv: pd.DataFrame, axes, panels) -> None:
    """Every line and band of ``axes`` (one Axes per test task of ``panels``, or one without eval_task) is the
    CSV's ``mean_over_seeds`` / ``band_low`` / ``band_high`` of that buffer (and task), to the bit."""
    drawn = 0
    for ax, task in zip(axes, panels):
        rows = csv if task is None else csv[csv["eval_task"] == task]
        for buffer, line_rows in rows.groupby("buffer", sort=False):
            per_step = line_rows.drop_duplicates("step").sort_values("step")
            (line,) = [ln for ln in ax.get_lines() if ln.get_gid() == f"buffer:{buffer}"]
            np.testing.assert_array_equal(line.get_xdata(), per_step["step"].to_numpy(float))
            np.testing.assert_array_equal(line.get_ydata(), per_step["mean_over_seeds"].to_numpy(float))
            band = _band_at(ax, f"band:{buffer}")
            assert sorted(band) == per_step["step"].astype(float).tolist()
            assert [band[float(s)] for s in per_step["step"]] == list(zip(per_step["band_low"], per_step["band_high"]))
            assert (per_step["n_seeds"] > 1).all() and (per_step["band_low"] < per_step["band_high"]).any()
            drawn += 1
    assert drawn >= 5, "every buffer of the shipped grid is drawn"


@pytest.mark.parametrize(("artifact_id", "setting", "panels"), [
    ("fig12", "prolonged", []), ("fig20", "frequent", []), ("fig22", "sine", [0]), ("fig23", "sine", None)])
def test_a_curve_figures_csv_holds_the_band_its_png_draws_on_the_shipped_runs(artifact_id, setting, panels, tmp_path):
    """The reward figures drawn from the shipped Pendulum quick runs, as their notebooks draw them: the CSV
    written beside the PNG, read back, holds each line and band the figure draws, and the per-seed values
    beside them give that band again (the report's bootstrap of the seeds present at each step)."""
    from curiosity_paper import notebook, plots
    from curiosity_replay.analysis import stats

    ctx, cfg, schedule, task_labels = notebook.start(artifact_id, env="pendulum", setting=setting, seeds="0-2",
                                                     figures=tmp_path, results=tmp_path / "results")
    runs = ctx.ensure_runs(missing="skip")
    assert len(runs) == 15, "the shipped quick grid: five buffers, three seeds"
    evals = ctx.table("eval")
    if panels is None:
        data = views.task_average_curves(evals)
        t = np.linspace(0, cfg.total_steps - 1, 50).astype(int)
        fig = plots.plot_task_average(data, schedule_t=t, schedule_value=schedule.values_array(t),
                                      value_label=cfg.param_name)
        axes, tasks = fig.axes[:1], [None]
    else:
        tasks = views.check_panels(panels, task_labels)
        data = views.return_curves(evals, tasks)
        fig = plots.plot_returns(data, task_labels=task_labels, change_points=schedule.change_points, panels=tasks)
        axes = fig.axes
    _assert_csv_is_drawn(data, axes, tasks)
    ctx.save_figure(fig, data)  # the notebook's writer
    csv = pd.read_csv(tmp_path / f"{artifact_id}.csv")
    pd.testing.assert_frame_equal(csv, data.reset_index(drop=True), check_dtype=False)
    # figures/<id>.csv as shipped: the same numbers, so the band it holds is the one its PNG draws.
    shipped = pd.read_csv(SHIPPED_FIGURES / f"{artifact_id}.csv")
    pd.testing.assert_frame_equal(shipped, csv)
    keys = ["buffer", "step"] if panels is None else ["buffer", "eval_task", "step"]
    for _, rows in list(csv.groupby(keys, sort=False))[::37]:
        mean, low, high = stats.bootstrap_mean_ci(rows.sort_values("seed")["return"].to_numpy())
        assert (mean, low, high) == tuple(rows[["mean_over_seeds", "band_low", "band_high"]].iloc[0])
