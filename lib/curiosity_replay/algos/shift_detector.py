"""A scale-free task separator: a runs rule on block medians of the log-curiosity.

The SNR rule of HRBTS (:mod:`curiosity_replay.algos.detector`; Pathmanathan, Díaz-Rodríguez, Del Ser 2023,
Eq. 1-4) needs three settings per environment: a window n, a quiet count k (scaled with the profile's
time) and a factor m whose candidate test σ > 1/m is a threshold in the curiosity's own units (0.667 for
Pendulum, 5 for Walker2d). The paper names that tuning as an open problem (paper §5.1).
:class:`LogShiftDetector` has one setting, a nominal in-control average run length ``arl`` (values between
false alarms), which is neither a
curiosity level nor a task length; everything else is fixed below and is the same for every environment
and profile.

Reasoning.

1. *Log scale.* Curiosity is a squared prediction error (summed over the heads' outputs, averaged over the
   ensemble): roughly c = s²·χ² with a scale s that a new task raises, because the models have not seen
   it. On y = ln c a task change is then a shift of location, and the noise, the log of a chi-square-type
   variable, has a spread that does not depend on s. Every decision below is made on differences of y
   divided by a spread of y, so multiplying the stream by any positive constant changes nothing: the rule
   is invariant to the curiosity's units, which the SNR rule is not. Monitoring the log of a squared error
   is the classical way to chart a scale (Crowder & Hamilton 1992, "An EWMA for monitoring a process
   standard deviation", J. Quality Technology 24(1)).
2. *Block medians.* The values are grouped in consecutive blocks of :data:`BLOCK`; each block is reduced to
   the median of its y. A median of 25 ignores a burst of up to 12 values (curiosity has bursts of a few
   steps inside an episode, which are no task change) and is close to Gaussian (asymptotic normality of
   the sample median), so the tested statistics are nearly independent and normal in control.
3. *Baseline.* A robust exponentially weighted mean μ̂ and scale σ̂ of the block medians, with half-life
   :data:`HALF_LIFE` blocks: each residual r = median − μ̂ is clipped at ±:data:`CLIP`·σ̂ (a Huber-type
   update; Cipra 1992, "Robust exponential smoothing", J. Forecasting 11(1)), μ̂ moves by a·r and σ̂ is the
   weighted mean of √(π/2)·|r| (the mean absolute deviation of a normal variable is σ·√(2/π)). The
   baseline follows slow drift, the fall of curiosity while a task is learnt and the moving task of the
   sine schedule, so drift is not declared a boundary; blocks that exceed the threshold are left out of
   it, so a change is not absorbed before it is declared.
4. *Decision.* The standardised block statistic is z = (median − μ̂)/σ̂. A block exceeds when z > c; a
   boundary fires on the last value of the second of :data:`RUN` = 2 consecutive exceeding blocks. This is
   a one-sided Shewhart chart with a runs rule (Western Electric, "Statistical Quality Control Handbook",
   1956; Champ & Woodall 1987, "Exact results for Shewhart control charts with supplementary runs rules",
   Technometrics 29(4)). A task change moves the log-level by many σ̂ at once, the case in which a
   Shewhart-type chart has the shortest delay, while the CUSUM's advantage, accumulating small sustained
   shifts, is what must *not* fire on drift. Two blocks instead of one reject a single odd block.
5. *The one setting.* With independent standard-normal z and p = 1 − Φ(c), the number of blocks until two
   consecutive exceedances has mean (1 + p)/p² (waiting time for a run of two successes in Bernoulli
   trials; Feller 1968, "An Introduction to Probability Theory and Its Applications" I, §XIII.7). So
   ``arl`` values between false alarms means c = Φ⁻¹(1 − p) with p the root of (1 + p)/p² = arl/BLOCK
   (:func:`threshold`). The ARL is nominal: block statistics of a real curiosity stream are positively
   correlated and heavier-tailed than normal, so the true in-control run length is shorter; the offline
   benchmark (``python -m benchmarks detectors``) measures it on the recorded stationary streams.
6. *After a boundary* the baseline restarts from the next :data:`WARMUP` blocks (the new task's level); σ̂
   carries over, the spread of ln χ² not depending on the level. Nothing is tested while the baseline
   (re)starts, and the very first block also sets σ̂ from its own spread (the standard error of a normal
   sample median, √(π/2)·σ/√BLOCK, with σ from the block's MAD).

The fixed constants are counts of values or blocks and dimensionless factors; they were chosen on the
recorded Pendulum streams and are not tuned per environment or profile.

Timing. A boundary is reported as the 0-based index of the value that triggered it, the last value of a
block. The first test is on block WARMUP + 1, so the earliest boundary is on value (WARMUP + RUN)·BLOCK − 1,
and after a boundary the next one needs another (WARMUP + RUN)·BLOCK values. A zero value (an exact zero
squared error) is floored at the smallest positive double before the logarithm.
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.stream_detector import StreamDetector, as_value
from curiosity_replay.validation import check_real

__all__ = [
    "BLOCK",
    "CLIP",
    "DEFAULT_ARL",
    "HALF_LIFE",
    "RUN",
    "TRACE_KEYS",
    "WARMUP",
    "LogShiftDetector",
    "detect_log_shift",
    "threshold",
]

#: Values per block (each block is reduced to the median of its log-values).
BLOCK: int = 25
#: Half-life of the baseline's exponential weights, in blocks (500 values).
HALF_LIFE: float = 20.0
#: Residuals are clipped at ±CLIP·σ̂ in the baseline update.
CLIP: float = 3.0
#: Consecutive exceeding blocks that make a boundary.
RUN: int = 2
#: Blocks that (re)start the baseline at the start and after every boundary; nothing is tested in them.
WARMUP: int = 2
#: The default (and recommended) nominal in-control average run length, in values.
DEFAULT_ARL: float = 1e10

#: Columns of a trace, one row per value: ``index`` (int64), ``value`` (float64), the block columns
#: ``block_median`` (the block's median log-value), ``baseline`` (μ̂ before the block), ``scale`` (σ̂ before
#: the block) and ``z`` (NaN while the baseline (re)starts), all four float64 and NaN except on a block's last
#: value, ``run`` (int64, consecutive exceeding blocks after the value) and ``boundary`` (bool).
TRACE_KEYS: tuple[str, ...] = ("index", "value", "block_median", "baseline", "scale", "z", "run", "boundary")

_TRACE_DTYPES: dict[str, type[np.generic]] = {
    "index": np.int64,
    "value": np.float64,
    "block_median": np.float64,
    "baseline": np.float64,
    "scale": np.float64,
    "z": np.float64,
    "run": np.int64,
    "boundary": np.bool_,
}
_STATE_KEYS: tuple[str, ...] = ("arl", "record_trace", "t", "block", "mu", "sd", "warm", "run", "boundaries",
                                "last_z")
_ALPHA = 1.0 - 0.5 ** (1.0 / HALF_LIFE)  # weight of the newest block in the baseline
_MEAN_ABS_TO_SD = math.sqrt(math.pi / 2.0)  # σ = √(π/2)·E|r| for a normal r; also the median's s.e. factor
_MAD_TO_SD = 1.0 / NormalDist().inv_cdf(0.75)  # σ = 1.4826·MAD for a normal sample
_FLOOR = 2.2250738585072014e-308  # smallest positive normal double: ln(0) is taken as ln of this
_SD_FLOOR = 1e-6  # σ̂ >= 1e-6 in log units: relative changes below 1e-6 are never significant
_NAN = math.nan


def _check_arl(arl: Any) -> float:
    # c > 0 needs p < 1/2, i.e. arl/BLOCK > (1 + 1/2)/(1/2)² = 6.
    return check_real("arl (nominal in-control average run length, values)", arl, 6.0 * BLOCK, math.inf,
                      low_open=True, high_open=True, hint=f"default {DEFAULT_ARL:g}")


def threshold(arl: float) -> float:
    """The z threshold c of the runs rule whose nominal in-control ARL is ``arl`` values (point 5 above).

    Solves (1 + p)/p² = arl/BLOCK for p in (0, 1/2) and returns c = Φ⁻¹(1 − p), for independent standard
    normal block statistics.

    Raises:
        ValueError: unless arl is finite and > 6·BLOCK (which makes c > 0).
    """
    r = _check_arl(arl) / BLOCK
    p = (1.0 + math.sqrt(1.0 + 4.0 * r)) / (2.0 * r)
    return -NormalDist().inv_cdf(p)


class LogShiftDetector(StreamDetector):
    """Streaming scale-free task-change detector (module docstring: reasoning and literature).

    ``update`` costs O(1) per value plus one sort of BLOCK values at the end of each block, in plain Python
    floats. The interface is :class:`~curiosity_replay.algos.detector.SNRDetector`'s: ``update``,
    ``boundaries``, ``n_seen``, ``trace`` (those three from their common base
    :class:`~curiosity_replay.algos.stream_detector.StreamDetector`), ``state_dict`` / ``check_state`` /
    ``load_state_dict``.

    Args:
        arl: the nominal in-control average run length in values (the one setting; > 6·BLOCK).
        record_trace: record one trace row per value (see :meth:`~StreamDetector.trace`).

    Raises:
        ValueError: if ``arl`` is out of range.

    Shape:
        trace(): dict of 1-D arrays of length ``n_seen`` (see :data:`TRACE_KEYS`).

    Example:
        >>> det = LogShiftDetector()
        >>> fired = det.update(0.003)  # False until WARMUP + RUN blocks have been seen
    """

    __slots__ = ("_arl", "_block", "_c", "_last_z", "_mu", "_run", "_sd", "_warm")

    def __init__(self, arl: float = DEFAULT_ARL, *, record_trace: bool = False) -> None:
        self._arl = _check_arl(arl)
        self._c = threshold(self._arl)
        super().__init__(_TRACE_DTYPES, record_trace)  # _t (values received), _boundaries, _tr
        self._block: list[float] = []  # log-values of the unfinished block
        self._mu = _NAN  # baseline location (log units)
        self._sd = _NAN  # baseline scale of a block median (log units); NaN until the first block ends
        self._warm = 0  # blocks absorbed by the current (re)start of the baseline, 0 … WARMUP
        self._run = 0  # consecutive exceeding blocks so far, 0 … RUN - 1
        self._last_z = _NAN

    # ------------------------------------------------------------------ parameters and latest stats

    @property
    def arl(self) -> float:
        """The nominal in-control average run length, in values."""
        return self._arl

    @property
    def threshold(self) -> float:
        """c, the z threshold of an exceeding block (:func:`threshold` of :attr:`arl`)."""
        return self._c

    @property
    def baseline(self) -> float:
        """μ̂, the baseline log-level of a block median; NaN before the first block ends."""
        return self._mu

    @property
    def scale(self) -> float:
        """σ̂, the baseline spread of a block median in log units; NaN before the first block ends."""
        return self._sd

    @property
    def z(self) -> float:
        """z of the latest tested block; NaN before the first test."""
        return self._last_z

    # ------------------------------------------------------------------ hot path

    def update(self, value: float) -> bool:
        """Feed one value (a curiosity, >= 0); return True iff a task boundary fires on it.

        Raises:
            ValueError: if ``value`` is negative, NaN or infinite, or a string or a bool
                (:func:`~curiosity_replay.algos.stream_detector.as_value`); the detector state is left unchanged.
        """
        # The buffers pass Python floats: one identity test, and the conversion only for other types.
        x = value if type(value) is float else as_value(value)
        if not x >= 0.0 or x == math.inf:  # also catches NaN
            raise ValueError(f"value must be a finite curiosity >= 0, got {value!r}")
        idx = self._t
        self._t = idx + 1
        block = self._block
        block.append(math.log(x if x > _FLOOR else _FLOOR))
        if len(block) < BLOCK:
            if self._tr is not None:
                self._tr.append(idx, x, _NAN, _NAN, _NAN, _NAN, self._run, False)
            return False
        ordered = sorted(block)
        med = ordered[BLOCK // 2]
        if self._sd != self._sd:  # NaN: the very first block sets the scale from its own spread
            mad = sorted(abs(v - med) for v in block)[BLOCK // 2]
            self._sd = max(_MEAN_ABS_TO_SD * _MAD_TO_SD * mad / math.sqrt(BLOCK), _SD_FLOOR)
        block.clear()
        mu0, sd0 = self._mu, self._sd
        fire = False
        z = _NAN
        if self._warm < WARMUP:
            self._warm += 1
            self._mu = med if self._warm == 1 else mu0 + (med - mu0) / self._warm
        else:
            z = (med - mu0) / sd0
            self._last_z = z
            if z > self._c:
                self._run += 1
                if self._run >= RUN:
                    fire = True
                    self._run = 0
                    self._warm = 0
                    self._boundaries.append(idx)
            else:
                self._run = 0
                r = min(max(z, -CLIP), CLIP) * sd0
                self._mu = mu0 + _ALPHA * r
                self._sd = max((1.0 - _ALPHA) * sd0 + _ALPHA * _MEAN_ABS_TO_SD * abs(r), _SD_FLOOR)
        if self._tr is not None:
            self._tr.append(idx, x, med, mu0, sd0, z, self._run, fire)
        return fire

    # ------------------------------------------------------------------ checkpointing

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue the stream bit-identically after :meth:`load_state_dict`.

        Returns:
            A dict of plain Python values and numpy arrays (copies).

        Shape:
            block: (n_seen % BLOCK,) float64 log-values; boundaries: (number of boundaries,) int64;
            trace columns: (n_seen,)
        """
        state: dict[str, Any] = {
            "arl": self._arl,
            "record_trace": self.record_trace,
            "t": self._t,
            "block": np.array(self._block, dtype=np.float64),
            "mu": self._mu,
            "sd": self._sd,
            "warm": self._warm,
            "run": self._run,
            "boundaries": np.array(self._boundaries, dtype=np.int64),
            "last_z": self._last_z,
        }
        if self._tr is not None:
            state["trace"] = self.trace()
        return state

    def check_state(self, state: Any) -> dict[str, Any]:
        """Validate a :meth:`state_dict` whole (nothing is assigned); return its entries converted.

        Raises:
            ValueError: naming the entry and what was expected.
        """
        self._check_state_keys(state, _STATE_KEYS)
        arl = sc.check_real("arl", state["arl"])
        if arl != self._arl:
            raise ValueError(f"state arl = {arl} differs from this detector's {self._arl}")
        self._check_record_trace(state)  # a bool equal to this detector's
        out: dict[str, Any] = {"t": sc.check_int("t", state["t"], 0)}
        t = out["t"]
        out["block"] = sc.check_array("block", state["block"], "f", (t % BLOCK,), finite=True).astype(np.float64)
        out["warm"] = sc.check_int("warm", state["warm"], 0, WARMUP)
        out["run"] = sc.check_int("run", state["run"], 0, RUN - 1)
        started = t >= BLOCK  # the first block sets both μ̂ and σ̂; they stay finite from then on
        for name in ("mu", "sd"):
            value = sc.check_real(name, state[name], finite=False)
            if started != math.isfinite(value):
                raise ValueError(f"state entry {name!r} = {value!r} must be "
                                 f"{'finite' if started else 'NaN before the first block ends'}")
            out[name] = value
        if started and not out["sd"] >= _SD_FLOOR:
            raise ValueError(f"state entry 'sd' = {out['sd']!r} must be >= {_SD_FLOOR}")
        if out["run"] and out["warm"] < WARMUP:
            raise ValueError("state entry 'run' must be 0 while the baseline (re)starts (warm < WARMUP)")
        out["last_z"] = sc.check_real("last_z", state["last_z"], finite=False)
        out.update(self._check_history(state, t))  # boundaries and trace
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state produced by :meth:`state_dict` (of a detector with the same ``arl``).

        Raises:
            ValueError: if the state does not pass :meth:`check_state`; the detector is then unchanged.
        """
        parsed = self.check_state(state)
        self._block = [float(v) for v in parsed["block"]]
        self._mu = parsed["mu"]
        self._sd = parsed["sd"]
        self._warm = parsed["warm"]
        self._run = parsed["run"]
        self._last_z = parsed["last_z"]
        self._load_history(parsed)  # t, boundaries and trace

    def __repr__(self) -> str:
        return (f"LogShiftDetector(arl={self._arl:g}, record_trace={self.record_trace}; n_seen={self._t}, "
                f"threshold={self._c:.3f}, boundaries={len(self._boundaries)})")


def detect_log_shift(signal: Any, arl: float = DEFAULT_ARL) -> np.ndarray:
    """Boundary indices of a whole curiosity stream under :class:`LogShiftDetector` (it is fed value by value).

    Args:
        signal: the curiosity stream (finite, >= 0).
        arl: the nominal in-control average run length in values.

    Returns:
        0-based indices of the values at which a boundary fires, ascending, int64.

    Raises:
        ValueError: on a bad ``arl`` or a negative, non-finite or non-1-D signal.

    Shape:
        signal: (L,); result: (number of boundaries,)
    """
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"signal must be 1-D, got shape {x.shape}")
    det = LogShiftDetector(arl)
    update = det.update
    for v in x.tolist():
        update(v)
    return np.asarray(det.boundaries, dtype=np.int64)
