"""SNR task-change detector: streaming (O(1) per value) and offline (vectorised) versions.

This is the task-boundary detector of Pathmanathan, Díaz-Rodríguez, Del Ser (2023), as the authors' code
runs it (SPEC §2 d, §3.7). It watches a scalar stream c(t) (the curiosity of each transition offered to
the long-term part of HRBTS / hcb_ts) and flags a hypothesised task boundary.

Definitions, over the window of the last n values (SPEC §3.7; paper Eq. 1-4):

* Eq. 1: μ(t) = mean of the last n values.
* Eq. 2: snr(t) = μ(t) / (σ(t) + δ), σ = population std (ddof 0) of the same window, δ = 1e-10.
* Candidate point: ``snr < m * μ``. This literal test is what the code evaluates.
* Eq. 3: the quiet count K is incremented on every tested non-candidate value and reset to 0 on every
  candidate (K counts values since the last *candidate*, not since the last boundary as the paper's
  text says).
* Eq. 4 is replaced by the rule that was actually run: **fire once, on a candidate, when K > k**
  (strict), then K ← 0. Read literally, Eq. 4 (I(t) = 1 if K ≥ k) would fire on every quiet step once
  K ≥ k; the code instead fires on the first candidate after more than k quiet values.

Equivalent form. Curiosity is a sum of squared errors, so μ ≥ 0. For μ > 0,
``snr < m·μ ⇔ 1/(σ+δ) < m ⇔ σ + δ > 1/m``: the "SNR" filter is a rolling-std threshold in which the
mean cancels (thresholds 0.667 for Pendulum, 0.4 for Hopper / Meta-World, 5 for Walker2d). For μ = 0
the test ``0 < 0`` is false, so an all-zero window is never a candidate. Hence the detector depends on
the scale of the curiosity signal: if its rolling spread never exceeds 1/m, nothing is ever detected.

Timing. Values with 0-based index t < n fill the window and are neither tested nor counted in K. The
first test happens on value t = n, whose window is values 1 … n. In general the value with index t ≥ n
is tested on the window ``signal[t-n+1 : t+1]``. A boundary is reported as the index of the value that
triggered it.

Two independent implementations are provided so that their agreement is a meaningful test:

* :class:`SNRDetector`: the streaming detector used in the buffers (ring of n float64 values, sliding
  mean and M2 updated in O(1), exact recompute from the ring every n updates to bound drift).
* :func:`rolling_stats`, :func:`detect`, :func:`detect_trace`: offline, vectorised over a whole signal
  with numpy (exact per-window statistics, K rule by index arithmetic). They never use the class.

Numerical guard (streaming only). The literal test is ill-conditioned at μ ≈ 0: a sliding mean that has
drifted to −1e-17 on a window that is really all zeros would flip the inequality and make the value a
candidate. The streaming detector therefore counts the zero and negative values inside its window (O(1))
and, when the window holds no negative value, clamps the mean to ≥ 0; when it holds only zeros, μ and M2
are set to exactly 0. Both are the exact statistics that numpy computes on such windows, so the two
implementations stay in agreement; the candidate test itself is unchanged.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.stream_detector import StreamDetector, as_value
from curiosity_replay.validation import check_int, check_real

__all__ = [
    "DELTA",
    "TRACE_KEYS",
    "SNRDetector",
    "detect",
    "detect_trace",
    "rolling_stats",
]

#: δ in snr = μ / (σ + δ) (SPEC §3.7).
DELTA: float = 1e-10

#: Columns of a detector trace (SPEC §5.1 item 4; the series of paper Fig. 2), one row per value:
#: ``index`` (int64), ``value``, ``mean``, ``std``, ``snr`` (float64; NaN while the window fills),
#: ``candidate`` (bool), ``quiet_count`` (int64, K after the update) and ``boundary`` (bool).
TRACE_KEYS: tuple[str, ...] = (
    "index",
    "value",
    "mean",
    "std",
    "snr",
    "candidate",
    "quiet_count",
    "boundary",
)

_TRACE_DTYPES: dict[str, type[np.generic]] = {
    "index": np.int64,
    "value": np.float64,
    "mean": np.float64,
    "std": np.float64,
    "snr": np.float64,
    "candidate": np.bool_,
    "quiet_count": np.int64,
    "boundary": np.bool_,
}

#: Entries every :meth:`SNRDetector.state_dict` holds (plus ``trace`` when recorded).
_STATE_KEYS: tuple[str, ...] = (
    "n",
    "k",
    "m",
    "record_trace",
    "window",
    "pos",
    "t",
    "mu",
    "m2",
    "since",
    "nzero",
    "nneg",
    "K",
    "boundaries",
    "last_mean",
    "last_std",
    "last_snr",
    "last_candidate",
)

_NAN = math.nan


def _check_params(n: Any, k: Any, m: Any) -> tuple[int, int, float]:
    """Validate (n, k, m) and return them as (int, int, float).

    Raises:
        ValueError: naming the offending parameter and its allowed range.
    """
    return (check_int("n (window length)", n, 1), check_int("k (quiet-count threshold)", k, 0),
            check_real("m (SNR factor)", m, 0.0, low_open=True))


class SNRDetector(StreamDetector):
    """Streaming SNR task-change detector (paper Eq. 1-4 as run by the authors' code; SPEC §3.7).

    ``update`` costs O(1) amortised and works on plain Python floats: the ring is a Python list, the
    mean and the sum of squared deviations M2 are updated by the exact sliding rule of SPEC §3.7
    (μ' = μ + (x_new − x_old)/n, M2' = M2 + (x_new − x_old)(x_new − μ' + x_old − μ)), and both are
    recomputed exactly from the ring (``math.fsum``, two passes) every n sliding updates so that
    rounding drift stays bounded. σ = sqrt(max(M2/n, 0)) is the population std.

    Args:
        n: window length, integer >= 1.
        k: quiet-count threshold, integer >= 0; a candidate fires when the quiet count K > k.
        m: SNR factor, finite and > 0; for μ > 0 a value is a candidate iff σ + δ > 1/m.
        record_trace: record one trace row per value (see :meth:`~StreamDetector.trace`).

    Raises:
        ValueError: if a parameter is out of range (the message names it).

    Shape:
        window: (n,) float64, internal ring of the last n values.
        trace(): dict of 1-D arrays of length ``n_seen`` (see :data:`TRACE_KEYS`).

    Example:
        >>> det = SNRDetector(600, 8000, 1.5)
        >>> fired = det.update(0.3)  # False while the window fills
    """

    __slots__ = (
        "_K",
        "_k",
        "_last_cand",
        "_last_mean",
        "_last_snr",
        "_last_std",
        "_m",
        "_m2",
        "_mu",
        "_n",
        "_nneg",
        "_nzero",
        "_pos",
        "_since",
        "_window",
    )

    def __init__(self, n: int, k: int, m: float, *, record_trace: bool = False) -> None:
        self._n, self._k, self._m = _check_params(n, k, m)
        super().__init__(_TRACE_DTYPES, record_trace)  # _t (values received), _boundaries, _tr
        self._window: list[float] = [0.0] * self._n
        self._pos = 0  # ring slot of the oldest value once the window is full
        self._mu = 0.0
        self._m2 = 0.0
        self._since = 0  # sliding updates since the last exact recompute
        self._nzero = 0  # zeros currently in the window
        self._nneg = 0  # negative values currently in the window
        self._K = 0
        self._last_mean = _NAN
        self._last_std = _NAN
        self._last_snr = _NAN
        self._last_cand = False

    # ------------------------------------------------------------------ parameters and latest stats

    @property
    def n(self) -> int:
        """Window length."""
        return self._n

    @property
    def k(self) -> int:
        """Quiet-count threshold (fire iff K > k on a candidate)."""
        return self._k

    @property
    def m(self) -> float:
        """SNR factor; the equivalent std threshold is 1/m."""
        return self._m

    @property
    def mean(self) -> float:
        """μ of the window of the latest value (Eq. 1); NaN while the window fills."""
        return self._last_mean

    @property
    def std(self) -> float:
        """Population σ of the window of the latest value; NaN while the window fills."""
        return self._last_std

    @property
    def snr(self) -> float:
        """snr = μ/(σ+δ) of the latest value (Eq. 2); NaN while the window fills."""
        return self._last_snr

    @property
    def candidate(self) -> bool:
        """Whether the latest value was a candidate (snr < m·μ); False while the window fills."""
        return self._last_cand

    @property
    def quiet_count(self) -> int:
        """K after the latest update: tested non-candidate values since the last candidate (Eq. 3)."""
        return self._K

    # ------------------------------------------------------------------ hot path

    def update(self, value: float) -> bool:
        """Feed one value; return True iff a task boundary fires on it (SPEC §3.7).

        Args:
            value: the next value of the stream (finite).

        Returns:
            True iff this value is a candidate and more than k tested non-candidate values came
            immediately before it. Always False for the first n values (window filling).

        Raises:
            ValueError: if ``value`` is NaN or infinite, or a string or a bool
                (:func:`~curiosity_replay.algos.stream_detector.as_value`); the detector state is left unchanged.

        This is a hot path, inlined on purpose: HRBTS offers every transition it keeps, once per env step, so the
        window update, the rolling moments and the test stay in one body with the state read into locals (a
        Python call per step for each part would cost more than the arithmetic it does).
        """
        # The buffers pass Python floats: one identity test, and the conversion only for other types.
        x = value if type(value) is float else as_value(value)
        if x - x != 0.0:  # NaN or ±inf (x - x is NaN for both); cheaper than math.isfinite
            raise ValueError(f"value must be finite, got {value!r}")
        n = self._n
        idx = self._t
        self._t = idx + 1
        w = self._window
        if idx < n:
            # Window filling: Welford update, no test.
            w[idx] = x
            if x == 0.0:
                self._nzero += 1
            elif x < 0.0:
                self._nneg += 1
            d = x - self._mu
            mu = self._mu + d / (idx + 1)
            self._m2 += d * (x - mu)
            self._mu = mu
            if idx + 1 == n:
                self._recompute()
            if self._tr is not None:
                self._tr.append(idx, x, _NAN, _NAN, _NAN, False, 0, False)
            return False

        pos = self._pos
        old = w[pos]
        w[pos] = x
        pos += 1
        self._pos = 0 if pos == n else pos
        if old == 0.0:
            self._nzero -= 1
        elif old < 0.0:
            self._nneg -= 1
        if x == 0.0:
            self._nzero += 1
        elif x < 0.0:
            self._nneg += 1

        since = self._since + 1
        if since >= n:
            self._recompute()  # exact μ and M2 from the ring; resets _since
            mu = self._mu
            m2 = self._m2
        else:
            self._since = since
            mu0 = self._mu
            dx = x - old
            mu = mu0 + dx / n
            m2 = self._m2 + dx * (x - mu + old - mu0)
            mu, m2 = self._clamp(mu, m2)
            self._mu = mu
            self._m2 = m2

        var = m2 / n
        sigma = math.sqrt(var) if var > 0.0 else 0.0
        snr = mu / (sigma + DELTA)
        self._last_mean = mu
        self._last_std = sigma
        self._last_snr = snr
        if snr < self._m * mu:  # candidate point (literal test of the authors' code)
            fire = self._K > self._k
            self._K = 0
            self._last_cand = True
            if fire:
                self._boundaries.append(idx)
            if self._tr is not None:
                self._tr.append(idx, x, mu, sigma, snr, True, 0, fire)
            return fire
        self._K += 1
        self._last_cand = False
        if self._tr is not None:
            self._tr.append(idx, x, mu, sigma, snr, False, self._K, False)
        return False

    def _recompute(self) -> None:
        """Exact two-pass μ and M2 from the ring (O(n), once every n updates)."""
        w = self._window
        n = self._n
        mu = math.fsum(w) / n
        m2 = math.fsum([(v - mu) * (v - mu) for v in w])
        self._mu, self._m2 = self._clamp(mu, m2)
        self._since = 0

    def _clamp(self, mu: float, m2: float) -> tuple[float, float]:
        """Exact μ = M2 = 0 for an all-zero window and μ >= 0 for a window without negative values, so
        rounding never turns a zero-mean window into a candidate (numpy gives the same values)."""
        if self._nneg == 0:
            if self._nzero == self._n:
                return 0.0, 0.0
            if mu < 0.0:
                return 0.0, m2
        return mu, m2

    # ------------------------------------------------------------------ checkpointing

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue the stream bit-identically after :meth:`load_state_dict`.

        Returns:
            A dict of plain Python values and numpy arrays (copies): parameters, the ring, its
            position, the running μ / M2 and their recompute counter, counters, the latest
            statistics, the boundaries and, when recorded, the trace.

        Shape:
            window: (n,) float64; trace columns: (n_seen,)
        """
        state: dict[str, Any] = {
            "n": self._n,
            "k": self._k,
            "m": self._m,
            "record_trace": self.record_trace,
            "window": np.array(self._window, dtype=np.float64),
            "pos": self._pos,
            "t": self._t,
            "mu": self._mu,
            "m2": self._m2,
            "since": self._since,
            "nzero": self._nzero,
            "nneg": self._nneg,
            "K": self._K,
            "boundaries": np.array(self._boundaries, dtype=np.int64),
            "last_mean": self._last_mean,
            "last_std": self._last_std,
            "last_snr": self._last_snr,
            "last_candidate": self._last_cand,
        }
        if self._tr is not None:
            state["trace"] = self.trace()
        return state

    def check_state(self, state: Any) -> dict[str, Any]:
        """Validate a :meth:`state_dict` whole (nothing is assigned); return its entries converted.

        Checks the parameters against this detector's, the types of every entry (counters are integers,
        ``mu`` and ``m2`` finite reals, the window finite), their ranges (``0 <= pos < n``, zeros and
        negatives counted in the window at most n, ``m2 >= 0`` up to rounding) and the trace's columns.

        Raises:
            ValueError: naming the entry and what was expected.
        """
        self._check_state_keys(state, _STATE_KEYS)
        params = (sc.check_int("n", state["n"], 1), sc.check_int("k", state["k"], 0), sc.check_real("m", state["m"]))
        if params != (self._n, self._k, self._m):
            raise ValueError(
                f"state parameters (n, k, m) = ({state['n']}, {state['k']}, {state['m']}) differ from "
                f"this detector's ({self._n}, {self._k}, {self._m})"
            )
        self._check_record_trace(state)
        window = state["window"]
        window = np.asarray(window, np.float64) if isinstance(window, list) else window
        window = sc.check_array("window", window, "f", None, finite=True).astype(np.float64)
        if window.shape != (self._n,):
            raise ValueError(f"state window has shape {window.shape}, expected ({self._n},)")
        t = sc.check_int("t", state["t"], 0)
        pos = sc.check_int("pos", state["pos"], 0, self._n - 1)
        out: dict[str, Any] = {"window": window, "t": t, "pos": pos}
        out["mu"], out["m2"] = sc.check_real("mu", state["mu"]), sc.check_real("m2", state["m2"])
        out["since"] = sc.check_int("since", state["since"], 0)
        out["nzero"] = sc.check_int("nzero", state["nzero"], 0, self._n)
        out["nneg"] = sc.check_int("nneg", state["nneg"], 0, self._n)
        out["K"] = sc.check_int("K", state["K"], 0)
        for name in ("last_mean", "last_std", "last_snr"):  # NaN while the window fills; inf when std = 0
            out[name] = sc.check_real(name, state[name], finite=False)
        if not isinstance(state["last_candidate"], (bool, np.bool_)):
            raise ValueError(f"state entry 'last_candidate' must be a bool; got {state['last_candidate']!r}")
        out["last_candidate"] = bool(state["last_candidate"])
        out.update(self._check_history(state, t))  # boundaries and trace
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state produced by :meth:`state_dict` (of a detector with the same parameters).

        Args:
            state: the dict returned by :meth:`state_dict`; it is copied, not aliased.

        Raises:
            ValueError: if n, k, m or ``record_trace`` differ from this detector's, or if the window,
                the trace or the counters have inconsistent shapes or values. The detector is left
                unchanged when this is raised.

        Shape:
            state["window"]: (n,); state["trace"][key]: (state["t"],)
        """
        parsed = self.check_state(state)
        self._window = [float(v) for v in parsed["window"]]
        self._pos = parsed["pos"]
        self._mu = parsed["mu"]
        self._m2 = parsed["m2"]
        self._since = parsed["since"]
        self._nzero = parsed["nzero"]
        self._nneg = parsed["nneg"]
        self._K = parsed["K"]
        self._last_mean = parsed["last_mean"]
        self._last_std = parsed["last_std"]
        self._last_snr = parsed["last_snr"]
        self._last_cand = parsed["last_candidate"]
        self._load_history(parsed)  # t, boundaries and trace

    def __repr__(self) -> str:
        return (
            f"SNRDetector(n={self._n}, k={self._k}, m={self._m}, record_trace={self.record_trace}; "
            f"n_seen={self._t}, K={self._K}, boundaries={len(self._boundaries)})"
        )


# ---------------------------------------------------------------------------------------------------
# Offline, vectorised implementation (independent of SNRDetector).


def _as_signal(signal: Any) -> np.ndarray:
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"signal must be 1-D, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal must be finite (no NaN or inf)")
    return x


def rolling_stats(signal: np.ndarray, n: int, *, chunk_elems: int = 1 << 22) -> tuple[np.ndarray, np.ndarray]:
    """Exact rolling mean and population std of the windows the detector tests (Eq. 1; SPEC §3.7).

    Index t >= n holds the statistics of ``signal[t-n+1 : t+1]`` (the window of the (t+1)-th value,
    tested by the streaming detector); indices t < n are NaN (window filling, no test). Each window is
    reduced exactly with ``numpy.mean`` / ``numpy.std`` over a ``sliding_window_view``, processed in
    chunks of about ``chunk_elems`` elements to bound memory. Cost O(len(signal)·n).

    Args:
        signal: the value stream (finite).
        n: window length, integer >= 1.
        chunk_elems: approximate number of window elements reduced per chunk.

    Returns:
        (mean, std), float64 arrays.

    Raises:
        ValueError: on a bad n or a non-finite or non-1-D signal.

    Shape:
        signal: (L,); mean, std: (L,)
    """
    n, _, _ = _check_params(n, 0, 1.0)
    x = _as_signal(signal)
    L = x.shape[0]
    mean = np.full(L, np.nan)
    std = np.full(L, np.nan)
    if L <= n:
        return mean, std
    # Row j of the view is signal[j : j+n], the window of index t = j+n-1. Tested rows: j = 1 … L-n.
    view = np.lib.stride_tricks.sliding_window_view(x, n)
    rows = max(1, int(chunk_elems) // n)
    for j0 in range(1, L - n + 1, rows):
        j1 = min(j0 + rows, L - n + 1)
        block = view[j0:j1]
        mean[j0 + n - 1 : j1 + n - 1] = block.mean(axis=1)
        std[j0 + n - 1 : j1 + n - 1] = block.std(axis=1)
    return mean, std


def detect_trace(signal: np.ndarray, n: int, k: int, m: float) -> dict[str, np.ndarray]:
    """Offline detector trace, vectorised (same columns as :meth:`SNRDetector.trace`; SPEC §3.7).

    Candidates are computed elementwise with the literal test ``snr < m·μ`` on :func:`rolling_stats`.
    The quiet count is obtained by index arithmetic: with p(t) the last candidate index ≤ t (or n−1 if
    none), K after value t is t − p(t) (0 on a candidate); a candidate c fires iff the count before it,
    c − 1 − p(c−1) (c − n for the first candidate), exceeds k.

    Args:
        signal: the value stream (finite).
        n: window length, integer >= 1.
        k: quiet-count threshold, integer >= 0.
        m: SNR factor, finite and > 0.

    Returns:
        dict with ``index``, ``value``, ``mean``, ``std``, ``snr``, ``candidate``, ``quiet_count``,
        ``boundary`` (NaN statistics, no candidate, K = 0 while the window fills).

    Raises:
        ValueError: on bad parameters or a non-finite or non-1-D signal.

    Shape:
        signal: (L,); every column: (L,)
    """
    n, k, m = _check_params(n, k, m)
    x = _as_signal(signal)
    L = x.shape[0]
    mean, std = rolling_stats(x, n)
    idx = np.arange(L, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        snr = mean / (std + DELTA)
        candidate = snr < m * mean  # NaN rows (t < n) compare False
    candidate[: min(n, L)] = False
    # p(t): last candidate index <= t, with n-1 standing for "start of testing".
    last = np.maximum.accumulate(np.where(candidate, idx, n - 1)) if L else idx
    quiet = np.where(idx >= n, idx - last, 0).astype(np.int64)
    # K before a candidate c = quiet[c-1] if c-1 >= n else 0.
    before = np.zeros(L, dtype=np.int64)
    if L > 1:
        before[1:] = quiet[:-1]
    boundary = candidate & (before > k)
    return {
        "index": idx,
        "value": x.copy(),
        "mean": mean,
        "std": std,
        "snr": snr,
        "candidate": candidate,
        "quiet_count": quiet,
        "boundary": boundary,
    }


def detect(signal: np.ndarray, n: int, k: int, m: float) -> np.ndarray:
    """Offline boundary indices of a whole signal, vectorised (SPEC §3.7; paper Eq. 1-3, Eq. 4 as run).

    Args:
        signal: the value stream (finite).
        n: window length, integer >= 1.
        k: quiet-count threshold, integer >= 0.
        m: SNR factor, finite and > 0.

    Returns:
        0-based indices of the values at which a boundary fires, ascending, int64. Equal to
        ``SNRDetector(n, k, m).boundaries`` after feeding the signal (up to rounding at values whose σ
        lies within ~1e-12 of the threshold).

    Raises:
        ValueError: on bad parameters or a non-finite or non-1-D signal.

    Shape:
        signal: (L,); result: (number of boundaries,)
    """
    tr = detect_trace(signal, n, k, m)
    return np.flatnonzero(tr["boundary"]).astype(np.int64)
