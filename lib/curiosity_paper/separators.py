"""Task separators replayed offline on the recorded curiosity streams, scored against the true change points.

Every HRBTS run stores its detector trace: the curiosity of every transition offered to the long-term part,
in offer order, with the transition's ``step`` and the boundaries the run's detector placed. This module
replays each stream through each detector and scores the detections against the true change points of the
run's schedule (its ``config``):

* a detection is *true* when it is the first one at or after a change point c and before both the next
  change point and c + ``max_latency`` steps; every other detection is *false*;
* precision = true / detections, recall = detected change points / change points;
* latency = the triggering transition's ``step`` − c, over the true detections (the buffer acts on it C_f
  steps later, SPEC §2 e, the same lag for every detector);
* false detections per 100 000 offered values (the rate on the stationary control, which has no change);
* the number of detections on the sine stream, whose task moves at every step (none is wanted).

Detectors: ``snr``, the paper's rule with the run's own (n, k, m), replayed by the offline implementation
:func:`curiosity_replay.algos.detector.detect`; and ``logshift``,
:class:`curiosity_replay.algos.shift_detector.LogShiftDetector` with one setting (``arl``) for every stream.
Each stream is first checked against the run's own detector (the one its config names, with its own
setting): that replay must give exactly the detections the run recorded. ``python -m benchmarks detectors``
prints the table; the report (:mod:`curiosity_paper.report`) sets it in ``paper/REPRODUCTION.md``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from curiosity_replay.algos.detector import detect
from curiosity_replay.algos.shift_detector import DEFAULT_ARL, detect_log_shift
from curiosity_replay.experiments.results import ResultsStore

#: Detections later than this many steps after a change point are not credited to it (default).
MAX_LATENCY = 2000
#: The detectors replayed, in the table's order.
DETECTORS = ("snr", "logshift")
#: Row order of the settings: the paper's prolonged one, the two detector controls, then the others.
SETTING_ORDER = ("prolonged", "prolonged_shifted", "prolonged_stationary", "frequent", "sine")
PROFILE_ORDER = ("quick", "paper")
#: The settings whose change points the goals require to be found exactly (recall 1, precision 1).
CHANGE_SETTINGS = ("prolonged", "prolonged_shifted")


def load_streams(results: Path, buffers: Iterable[str] = ("hrbts",)) -> list[dict[str, Any]]:
    """The recorded detector streams of every finished run of ``buffers`` under ``results``.

    Returns:
        One dict per run with a ``detector`` table, sorted by setting, profile and seed: run_id, env,
        setting, profile, seed, ``values`` (float64, the offered curiosities), ``steps`` (int64, each
        offer's transition step), ``recorded`` (int64 offer indices of the recorded boundaries),
        ``change_points`` (the schedule's change points after step 0), ``detector`` (the run's n, k, m),
        ``kind`` and ``arl`` (the detector the run itself used, whose detections ``recorded`` holds) and
        ``overrides`` (the run's config overrides: ``{}`` for the paper's configuration).
    """
    store = ResultsStore(results)
    out = []
    for run in store.runs():
        meta = run.meta
        if meta.get("buffer") not in tuple(buffers) or "detector" not in run.tables:
            continue
        table = run.table("detector")
        cfg = meta["config"]
        out.append({
            "run_id": run.run_id, "env": meta["env"], "setting": meta["setting"], "profile": meta["profile"],
            "seed": int(meta["seed"]), "values": table["value"].to_numpy(np.float64),
            "steps": table["step"].to_numpy(np.int64),
            "recorded": np.flatnonzero(table["boundary"].to_numpy(bool)).astype(np.int64),
            "change_points": [int(c) for c in cfg["change_points"] if int(c) > 0],
            "detector": {key: cfg["detector"][key] for key in ("n", "k", "m")},
            "kind": cfg["detector"].get("kind", "snr"), "arl": float(cfg["detector"].get("arl", DEFAULT_ARL)),
            "overrides": dict(meta.get("overrides") or {}),
        })

    def order(s: dict[str, Any]) -> tuple[Any, ...]:
        setting = SETTING_ORDER.index(s["setting"]) if s["setting"] in SETTING_ORDER else len(SETTING_ORDER)
        profile = PROFILE_ORDER.index(s["profile"]) if s["profile"] in PROFILE_ORDER else len(PROFILE_ORDER)
        return (s["env"], setting, s["setting"], profile, s["profile"], s["seed"])

    return sorted(out, key=order)


def score(detections: Sequence[int], change_points: Sequence[int], n_values: int,
          max_latency: int = MAX_LATENCY) -> dict[str, Any]:
    """Score detection steps against change points (the rules of the module docstring).

    Args:
        detections: steps of the triggering transitions, ascending.
        change_points: the true change points (steps > 0), ascending.
        n_values: length of the stream (for the rate per 100 000 values).
        max_latency: latest credited detection after a change point, in steps.

    Returns:
        detections, true, false, change_points, found, precision and recall (None where undefined: no
        detection, no change point), latencies (list), mean_latency and worst_latency (None without a
        true detection), false_per_100k.
    """
    cps = [int(c) for c in change_points]
    found: dict[int, int] = {}
    for d in detections:
        before = [j for j, c in enumerate(cps) if c <= d]
        if not before:
            continue
        j = before[-1]
        end = min(cps[j + 1] if j + 1 < len(cps) else math.inf, cps[j] + max_latency)
        if j not in found and d < end:
            found[j] = int(d) - cps[j]
    n_det = len(detections)
    true = len(found)
    latencies = [found[j] for j in sorted(found)]
    return {
        "detections": n_det, "true": true, "false": n_det - true, "change_points": len(cps), "found": true,
        "precision": true / n_det if n_det else None, "recall": true / len(cps) if cps else None,
        "latencies": latencies, "mean_latency": float(np.mean(latencies)) if latencies else None,
        "worst_latency": max(latencies) if latencies else None,
        "false_per_100k": (n_det - true) * 1e5 / n_values if n_values else None,
    }


def run_detectors(streams: list[dict[str, Any]], arl: float, max_latency: int = MAX_LATENCY) -> dict[str, Any]:
    """Replay every stream through every detector of :data:`DETECTORS` and score it.

    Returns:
        ``rows`` (one per stream and detector: the run key, the run's own detector ``run_detector``, the
        replayed detector and its setting, the detections' steps and :func:`score`'s entries, plus
        ``reproduces_recorded`` on the row that replays the run's own detector with the run's own setting),
        ``reproduced`` (streams on which that replay gives exactly the recorded boundaries) and ``streams``.
    """
    rows = []
    reproduced = 0
    for s in streams:
        for name in DETECTORS:
            idx = _replay(name, s, arl)
            steps = [int(s["steps"][i]) for i in idx]
            row: dict[str, Any] = {key: s[key] for key in ("run_id", "env", "setting", "profile", "seed")}
            row["run_detector"] = _run_label(s)
            row["detector"] = name
            row["setting_of_detector"] = (f"n={s['detector']['n']}, k={s['detector']['k']}, m={s['detector']['m']}"
                                          if name == "snr" else f"arl={arl:g}")
            row["detection_steps"] = steps
            row.update(score(steps, s["change_points"], len(s["values"]), max_latency))
            if name == s["kind"]:
                own = idx if name == "snr" or s["arl"] == arl else _replay(name, s, s["arl"])
                row["reproduces_recorded"] = bool(np.array_equal(own, s["recorded"]))
                reproduced += row["reproduces_recorded"]
            rows.append(row)
    return {"rows": rows, "reproduced": reproduced, "streams": len(streams)}


def _replay(name: str, stream: dict[str, Any], arl: float) -> np.ndarray:
    """Offer indices at which detector ``name`` fires on ``stream`` (``arl`` for logshift)."""
    if name == "snr":
        return detect(stream["values"], **stream["detector"])
    return detect_log_shift(stream["values"], arl)


def _run_label(stream: dict[str, Any]) -> str:
    """The detector the run itself used, as its table names it: ``snr`` or ``logshift``, plus any other
    override of the run (``task_similarity=True``), so a live variant's stream is never read as the paper's."""
    extra = [f"{k}={v}" for k, v in sorted(stream["overrides"].items()) if k not in ("detector.kind", "detector.arl")]
    return " ".join([stream["kind"], *extra])


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}" if value != int(value) or digits == 0 else f"{value:.0f}"
    return str(value)


def goals(rows: list[dict[str, Any]], candidate: str = "logshift", baseline: str = "snr") -> list[dict[str, Any]]:
    """The goals of the scale-free separator, each checked on the rows: name, holds (bool) and detail."""
    def pick(det: str, settings: Iterable[str], profile: str | None = None) -> list[dict[str, Any]]:
        return [r for r in rows if r["detector"] == det and r["setting"] in tuple(settings)
                and (profile is None or r["profile"] == profile)]

    out = []
    change = pick(candidate, CHANGE_SETTINGS)
    exact = [r for r in change if r["recall"] == 1 and r["precision"] == 1]
    out.append({"goal": "recall 1 and precision 1 on every prolonged and shifted-control stream",
                "holds": bool(change) and len(exact) == len(change),
                "detail": f"{len(exact)} of {len(change)} streams"})
    for profile in sorted({r["profile"] for r in change}, key=lambda p: PROFILE_ORDER.index(p)
                          if p in PROFILE_ORDER else len(PROFILE_ORDER)):
        lat_c = [v for r in pick(candidate, CHANGE_SETTINGS, profile) for v in r["latencies"]]
        lat_b = [v for r in pick(baseline, CHANGE_SETTINGS, profile) for v in r["latencies"]]
        if not lat_c or not lat_b:
            out.append({"goal": f"latency no worse than the SNR rule's ({profile})", "holds": False,
                        "detail": "no true detection to compare"})
            continue
        holds = max(lat_c) <= max(lat_b) and np.mean(lat_c) <= np.mean(lat_b)
        out.append({"goal": f"latency no worse than the SNR rule's ({profile}, mean and worst)", "holds": bool(holds),
                    "detail": f"{candidate} mean {np.mean(lat_c):.0f}, worst {max(lat_c)}; "
                              f"{baseline} mean {np.mean(lat_b):.0f}, worst {max(lat_b)} steps"})
    stationary = pick(candidate, ("prolonged_stationary",))
    n_stat = sum(r["detections"] for r in stationary)
    out.append({"goal": "no detection on the stationary controls", "holds": bool(stationary) and n_stat == 0,
                "detail": f"{n_stat} detections on {len(stationary)} streams"})
    sine_c = sum(r["detections"] for r in pick(candidate, ("sine",)))
    sine_b = sum(r["detections"] for r in pick(baseline, ("sine",)))
    per_stream = all(c["detections"] <= b["detections"] for c, b in zip(pick(candidate, ("sine",)),
                                                                        pick(baseline, ("sine",))))
    out.append({"goal": "fewer detections than the SNR rule on the sine streams (in total, none more on any)",
                "holds": bool(pick(candidate, ("sine",))) and sine_c < sine_b and per_stream,
                "detail": f"{candidate} {sine_c}, {baseline} {sine_b}"})
    return out


def render(result: dict[str, Any]) -> str:
    """The Markdown table of :func:`run_detectors`' rows, the SNR reproduction line and the goals."""
    lines = [
        f"Each run's own detector replayed offline (the SNR rule by curiosity_replay.algos.detector.detect with "
        f"the run's n, k, m; logshift with the run's arl) reproduces the recorded detections exactly on "
        f"{result['reproduced']} of {result['streams']} streams.",
        f"logshift: one setting for every stream, arl = {result['arl']:g} values (z threshold "
        f"{result['threshold']:.3f}); a detection counts when it is the first within {result['max_latency']} "
        "steps of a change point and before the next one.",
        "",
        "| env | setting | profile | seed | run's detector | detector | detections | true / change points | precision "
        "| recall | mean latency | worst latency | false / 100k | detection steps |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        steps = ", ".join(map(str, r["detection_steps"][:8])) + (" …" if len(r["detection_steps"]) > 8 else "")
        lines.append(
            f"| {r['env']} | {r['setting']} | {r['profile']} | {r['seed']} | {r['run_detector']} | {r['detector']} "
            f"| {r['detections']} "
            f"| {r['true']} / {r['change_points']} | {_fmt(r['precision'])} | {_fmt(r['recall'])} "
            f"| {_fmt(r['mean_latency'], 0)} | {_fmt(r['worst_latency'])} | {_fmt(r['false_per_100k'], 1)} "
            f"| {steps or 'none'} |")
    lines += ["", "Goals of the scale-free separator (logshift against snr):", ""]
    lines += [f"- {'holds' if g['holds'] else 'FAILS'}: {g['goal']} ({g['detail']})" for g in result["goals"]]
    return "\n".join(lines)
