"""Is the data after a detected boundary a task the task-separated reservoir already holds?

HRBTS opens a new sub-reservoir at every detected boundary, so a task that is met several times gets
several sub-reservoirs and a larger share of the buffer than the others (Pathmanathan, Díaz-Rodríguez,
Del Ser 2023, paper §5.1, the second open problem). With ``task_similarity`` on, a boundary first
gathers a short *probe* of the transitions that follow it and asks, for every sub-reservoir held, whether
the probe is new to that sub-reservoir's data. The probe's task is the held task that finds it least new,
provided that one does not find it significantly new; otherwise it is a new task.

Reasoning.

1. *What identifies a task.* The tasks of this project are environment parameters (a pendulum's length,
   a robot's power) or Meta-World tasks: what changes is the dynamics p(s' | s, a), while the states
   visited also move as the policy learns, within a task as much as across tasks. So the test compares
   dynamics, not the distribution of (s, a, s'): a two-sample test on the joint distribution would call
   the same task new whenever the policy has changed.
2. *A model per sub-reservoir.* Each held sub-reservoir's *side sample* (point 7) fits a least-squares
   model of the state change Δs = s' − s on the features of (s, a): affine, or with all second-order
   monomials where the sample holds :data:`OBS_PER_PARAMETER` rows per coefficient (Harrell 2015, "Regression Modeling
   Strategies", 2nd ed., section 4.4: about 15 observations per parameter). This is the paper's own notion of
   novelty, the error of a forward model trained on experience (paper §2.2.1, Fig. 1), asked per task:
   data of the task a model was fit on do not surprise it, data of another task do. A linear model is
   enough for the question: Pendulum's θ̈ = 3g/(2l)·sin θ + 3/(m l²)·u is linear in (sin θ, u), with
   coefficients that change with l.
3. *Surprise.* A row's surprise under a model is its squared residual, each output dimension divided by
   the model's own residual variance in that dimension, summed, and divided by 1 + h, h the row's leverage
   (the prediction-interval variance of least squares): the negative Gaussian log-likelihood of a new row
   up to constants. Dimensions the model predicts exactly weigh most, and the units of the observation
   cancel.
4. *The test.* The model is fit on alternate blocks, as long as the probe, of the side sample's rows in
   arrival order; the other blocks are held out (whole blocks, so that a held-out row's neighbours in time
   are not in the fit). When the m held-out rows are fewer than the probe's n rows, the probe is thinned
   evenly to m rows: every pair of the test is then a distinct probe row and a distinct reference row (a
   reused reference row would count twice while the test counts it once, and make it over-confident).
   Each probe row is matched to its nearest held-out row in the model's input space, without replacement
   (Rosenbaum 1989, "Optimal matching for observational studies", JASA 84(408)), so that the reference
   visits the states the probe visits: where a model fits worse, both are more surprising. A one-sided
   Wilcoxon-Mann-Whitney rank-sum test of "the probe is more surprising than the matched held-out rows"
   (Mann & Whitney 1947, Ann. Math. Statist. 18(1)), in its normal approximation with the tie correction,
   gives z and the p-value; ranks make it free of the surprise's scale and of its distribution.
5. *The decision.* The closest held task is the one of smallest effect size U/(n1·n2), the share of
   pairs in which the probe row is the more surprising (ties: the lower index), not of smallest z, which
   grows with √n and so would favour a candidate tested on fewer rows. The probe
   returns to it when its p-value is at least :data:`ALPHA`; so a true recurrence is opened as a new task
   with probability about ALPHA, the threshold being a false-alarm rate, not a distance. The probe's rows
   are consecutive, hence serially dependent, which makes the p-values smaller than nominal: the level is
   set low (1e-3) for that reason, and an error of this kind opens a new sub-reservoir, the paper's own
   behaviour. A sub-reservoir too small to fit the affine model is no candidate, and neither is one whose
   test could not reach ALPHA at all: with n pairs the largest attainable z, every probe row above every
   reference row, is √(3n²/(2n + 1)) (:func:`min_p_value`), whose p-value is below 1e-3 only from n = 7 on.
   A probe of fewer rows (cut short by the next boundary, thinned to few held-out rows, or a detector of
   small n or k) would otherwise always return; it is called new instead, the error of the paper's own
   rule. The sub-reservoir in use
   before the boundary is a candidate too: a detector's false alarm then returns to it.
6. *The probe's length* comes from the detector: the SNR rule's window n, capped at k + 1 so that the
   probe ends before the rule can fire again; the log-shift rule's (WARMUP + RUN)·BLOCK values, the
   shortest spacing of its boundaries. The decision is a function of the probe and the side samples, so
   it is as deterministic as the buffer.
7. *The side sample.* The test does not read a sub-reservoir's kept rows: with curiosity keys (hcb_ts)
   those are its most curious rows, the ones a model fits worst, which would make every probe look
   familiar. Each sub-reservoir instead keeps :class:`SideSample`, a uniform reservoir sample (Vitter 1985,
   "Random sampling with a reservoir", ACM TOMS 11(1), Algorithm R) of the rows (s, a, Δs) of every
   transition offered to it, kept or not, :func:`side_rows` rows at most, drawn from a generator of its
   own seeded by the buffer's seed (the buffer's own draws stay what they are). The same for every key.
8. *Detection latency.* A detector fires some offers after the true change, so the last offers before a
   boundary are already the new task's, in the side sample of the sub-reservoir in use: they would make
   the probe look familiar to it. The test therefore leaves out the side rows that arrived in the last W
   offers before the boundary (the probe's first row), W the detector's window (:class:`ProbeState`'s
   ``latency``): for the SNR rule its n, since a change is seen once its values fill the window of the
   last n values, on which the rule fires; for the log-shift rule the probe's length (WARMUP + RUN)·BLOCK,
   since it fires on the last value of RUN exceeding blocks, at most (RUN + 1)·BLOCK values after a
   change that falls inside a block, and the WARMUP blocks bound it further. A later detection still
   leaks; a row left out of a recurrence's own test only makes the test a little smaller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc

__all__ = [
    "ALPHA",
    "OBS_PER_PARAMETER",
    "ProbeState",
    "Match",
    "SideSample",
    "choose_match",
    "design_matrix",
    "fit_dynamics",
    "min_p_value",
    "rank_sum",
    "rank_sum_test",
    "side_rows",
    "surprise",
]

#: Level of the rank-sum test: a true recurrence is opened as a new task with about this probability.
ALPHA: float = 0.001
#: Rows per coefficient the second-order model needs (else the affine one; Harrell 2015, section 4.4).
OBS_PER_PARAMETER: int = 15
#: At most this many fit rows and as many held-out rows per sub-reservoir, evenly spaced in arrival order
#: (the cost of a decision, not its statistics: far more rows than coefficients).
MAX_ROWS: int = 5_000
#: A side sample holds this many probe lengths of rows (two fit blocks, two held-out blocks of a full probe)
#: and at least :data:`MIN_SIDE_ROWS`.
SIDE_PROBES: int = 4
#: The smallest side sample (its fit half holds 15 rows per coefficient of a second-order model of 10 inputs).
MIN_SIDE_ROWS: int = 2_000
#: The side samples' generator: ``numpy.random.default_rng((buffer seed, SIDE_STREAM))``.
SIDE_STREAM: int = 0x51DE
# The residual variance of a dimension is floored at this fraction of the target's variance (plus the
# smallest normal double), so a dimension that one sub-reservoir predicts exactly stays finite.
_VAR_FLOOR = 1e-12
_TINY = 2.2250738585072014e-308


def design_matrix(x: np.ndarray, degree: int) -> np.ndarray:
    """Features of the inputs x = (s, a): a constant, x, and for ``degree`` 2 every product x_i·x_j (i ≤ j).

    Shape:
        x: (k, d) -> (k, 1 + d) for degree 1, (k, 1 + d + d(d + 1)/2) for degree 2; float64
    """
    x = np.asarray(x, np.float64)
    cols = [np.ones((len(x), 1)), x]
    if degree == 2:
        i, j = np.triu_indices(x.shape[1])
        cols.append(x[:, i] * x[:, j])
    return np.concatenate(cols, axis=1)


def n_parameters(d: int, degree: int) -> int:
    """Coefficients per output of :func:`design_matrix` for d inputs."""
    return 1 + d + (d * (d + 1) // 2 if degree == 2 else 0)


@dataclass(frozen=True)
class DynamicsModel:
    """A least-squares model of Δs on features of (s, a), with its per-dimension residual variance.

    Shape:
        mean, scale: (d,) input standardisation; coef: (p, S); var: (S,); gram_inv: (p, p), (ZᵀZ)⁺ of the fit
    """

    degree: int
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    var: np.ndarray
    gram_inv: np.ndarray


def fit_dynamics(x: np.ndarray, y: np.ndarray) -> DynamicsModel | None:
    """Fit y on the features of x (point 2 of the module docstring); None when the rows are too few for
    the affine model (no more rows than coefficients).

    Shape:
        x: (k, d) inputs (s, a); y: (k, S) targets Δs
    """
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    k, d = x.shape
    degree = 2 if k >= OBS_PER_PARAMETER * n_parameters(d, 2) else 1
    if k <= n_parameters(d, 1):
        return None
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale == 0.0] = 1.0  # a constant input carries no information; the intercept absorbs it
    z = design_matrix((x - mean) / scale, degree)
    coef, *_ = np.linalg.lstsq(z, y, rcond=None)
    resid = y - z @ coef
    dof = max(k - z.shape[1], 1)
    var = np.maximum((resid**2).sum(axis=0) / dof, _VAR_FLOOR * y.var(axis=0) + _TINY)
    return DynamicsModel(degree, mean, scale, coef, var, np.linalg.pinv(z.T @ z))


def surprise(model: DynamicsModel, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Σ_dims residual² / (residual variance · (1 + h)) of each row under ``model`` (point 3), with h = zᵀ(ZᵀZ)⁻¹z
    the row's leverage: the variance of a new row's prediction error is σ²(1 + h), the classical prediction
    interval of least squares, so rows far from the fit's inputs are not more surprising for that alone.

    Shape:
        x: (k, d); y: (k, S) -> (k,) float64
    """
    z = design_matrix((np.asarray(x, np.float64) - model.mean) / model.scale, model.degree)
    resid = np.asarray(y, np.float64) - z @ model.coef
    leverage = ((z @ model.gram_inv) * z).sum(axis=1)  # diag(Z G Zᵀ) without the (k, k) product
    return (resid**2 / model.var).sum(axis=1) / (1.0 + np.maximum(leverage, 0.0))


def min_p_value(n1: int, n2: int) -> float:
    """The smallest p-value :func:`rank_sum_test` can give for samples of n1 and n2 values without ties:
    U = n1·n2, z_max = √(3·n1·n2 / (n1 + n2 + 1)), p = 1 − Φ(z_max) (1 for an empty sample)."""
    if n1 < 1 or n2 < 1:
        return 1.0
    z_max = math.sqrt(3.0 * n1 * n2 / (n1 + n2 + 1))
    return 0.5 * math.erfc(z_max / math.sqrt(2.0))


def rank_sum_test(new: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """One-sided Wilcoxon-Mann-Whitney test that ``new`` is stochastically larger than ``ref`` (point 4).

    Normal approximation of U with average ranks for ties and the tie-corrected variance.

    Returns:
        (z, p): the standardised U of ``new`` and the upper-tail p-value 1 − Φ(z) (z = 0, p = 1 when every
        value is tied).

    Shape:
        new: (n1,), ref: (n2,), n1, n2 >= 1
    """
    u, zval, p = rank_sum(new, ref)
    return zval, p


def rank_sum(new: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """:func:`rank_sum_test` with the Mann-Whitney U of ``new`` first: (U, z, p); U/(n1·n2) is the effect
    size, the share of pairs in which ``new`` is the larger (ties count one half)."""
    n1, n2 = len(new), len(ref)
    pooled = np.concatenate([np.asarray(new, np.float64), np.asarray(ref, np.float64)])
    _, inverse, counts = np.unique(pooled, return_inverse=True, return_counts=True)
    # Average rank of each distinct value: the ranks below it plus the mean of its own run of ties.
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ranks = (first + (counts + 1) / 2.0)[inverse]
    u = ranks[:n1].sum() - n1 * (n1 + 1) / 2.0
    n = n1 + n2
    var = n1 * n2 / 12.0 * ((n + 1) - float((counts**3 - counts).sum()) / (n * (n - 1) if n > 1 else 1))
    if var <= 0.0:
        return float(u), 0.0, 1.0
    zval = (u - n1 * n2 / 2.0) / math.sqrt(var)
    return float(u), zval, 0.5 * math.erfc(zval / math.sqrt(2.0))


@dataclass(frozen=True)
class Match:
    """The decision on one probe: the closest held sub-reservoir and whether the probe returns to it.

    Attributes:
        target: index of the sub-reservoir the probe returns to; None: a new task.
        closest: index of the candidate of smallest effect; None when no sub-reservoir was a candidate.
        z, p: per held sub-reservoir, the rank-sum statistic and p-value (NaN: not a candidate, too small
            to fit or too few pairs for the test to reach its level).
        effect: per held sub-reservoir, U/(n1·n2) (NaN: not a candidate).

    Shape:
        z, p, effect: (T,) float64
    """

    target: int | None
    closest: int | None
    z: np.ndarray
    p: np.ndarray
    effect: np.ndarray


def _halves(x: np.ndarray, y: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows (in arrival order) in alternate blocks of ``block``: the even blocks fit, the odd ones are held
    out, each thinned evenly to at most MAX_ROWS. Whole blocks, so that a held-out row's neighbours in time
    are not in the fit (they would make its error look in-sample)."""
    even = (np.arange(len(x)) // max(block, 1)) % 2 == 0
    if even.all():  # fewer rows than one block: alternate rows instead
        even = np.arange(len(x)) % 2 == 0
    fit_x, fit_y, hold_x, hold_y = x[even], y[even], x[~even], y[~even]
    step_fit = -(-len(fit_x) // MAX_ROWS)
    step_hold = -(-len(hold_x) // MAX_ROWS)
    return fit_x[::step_fit], fit_y[::step_fit], hold_x[::step_hold], hold_y[::step_hold]


def matched_reference(model: DynamicsModel, probe_x: np.ndarray, hold_x: np.ndarray) -> np.ndarray:
    """For each probe row in turn, the nearest held-out row not matched yet, in the model's standardised
    input space (greedy nearest-neighbour matching without replacement; Rosenbaum 1989, "Optimal matching
    for observational studies", JASA 84(408)). Without replacement, so that the reference is as many
    distinct rows as the probe: the caller passes at most as many probe rows as there are held-out rows
    (:func:`choose_match` thins the probe), since a reused reference row would count twice in the test.

    Raises:
        ValueError: more probe rows than held-out rows.

    Shape:
        probe_x: (n, d); hold_x: (m, d), n <= m -> (n,) int64, distinct
    """
    if len(probe_x) > len(hold_x):
        raise ValueError(f"{len(probe_x)} probe rows cannot be matched without replacement to {len(hold_x)} "
                         "held-out rows; thin the probe first")
    px = (np.asarray(probe_x, np.float64) - model.mean) / model.scale
    hx = (np.asarray(hold_x, np.float64) - model.mean) / model.scale
    dist = (hx**2).sum(axis=1)[None, :] - 2.0 * px @ hx.T  # squared distance up to a per-row constant
    out = np.empty(len(px), np.int64)
    used = np.zeros(len(hx), bool)
    for i in range(len(px)):
        row = np.where(used, np.inf, dist[i])
        out[i] = int(np.argmin(row))
        used[out[i]] = True
    return out


def choose_match(held: list[tuple[np.ndarray, np.ndarray]], probe_x: np.ndarray, probe_y: np.ndarray,
                 alpha: float = ALPHA) -> Match:
    """Decide the probe's task among the held sub-reservoirs (points 4 and 5 of the module docstring).

    Args:
        held: per sub-reservoir, its rows' inputs (s, a) and targets Δs in arrival order.
        probe_x, probe_y: the probe's inputs and targets.
        alpha: level of the rank-sum test.

    Shape:
        held[j]: ((n_j, S + A), (n_j, S)); probe_x: (n, S + A); probe_y: (n, S)
    """
    z = np.full(len(held), np.nan)
    p = np.full(len(held), np.nan)
    effect = np.full(len(held), np.nan)
    for j, (x, y) in enumerate(held):
        if len(x) < 2:
            continue
        fit_x, fit_y, hold_x, hold_y = _halves(x, y, len(probe_x))
        model = fit_dynamics(fit_x, fit_y)
        pairs = min(len(probe_x), len(hold_x))
        if model is None or min_p_value(pairs, pairs) >= alpha:  # no fit, or a test that cannot reject
            continue
        px, py = probe_x, probe_y
        if len(px) > len(hold_x):  # at most one probe row per held-out row: thin the probe evenly
            keep = (np.arange(len(hold_x)) * len(px)) // len(hold_x)
            px, py = px[keep], py[keep]
        new = surprise(model, px, py)
        ref = surprise(model, hold_x, hold_y)[matched_reference(model, px, hold_x)]
        u, z[j], p[j] = rank_sum(new, ref)
        effect[j] = u / (len(new) * len(ref))
    if np.isnan(z).all():
        return Match(None, None, z, p, effect)
    closest = int(np.nanargmin(effect))
    return Match(closest if p[closest] >= alpha else None, closest, z, p, effect)


def side_rows(length: int) -> int:
    """Rows a side sample holds for probes of ``length`` rows (point 7): SIDE_PROBES·length, at least
    MIN_SIDE_ROWS; so a full probe meets at least as many held-out rows as it has."""
    return max(SIDE_PROBES * int(length), MIN_SIDE_ROWS)


class SideSample:
    """A uniform reservoir sample of the rows offered to one sub-reservoir (point 7; Algorithm R).

    Attributes:
        x, y: inputs (s, a) and targets Δs of the first ``min(seen, size)`` rows.
        arrival: the buffer's arrival stamp of each row (the test orders the rows by it).
        seen: rows offered so far.

    Shape:
        x: (size, S + A); y: (size, S) float64; arrival: (size,) int64
    """

    def __init__(self, size: int, x_dim: int, y_dim: int) -> None:
        self.size = int(size)
        self.x = np.zeros((self.size, x_dim))
        self.y = np.zeros((self.size, y_dim))
        self.arrival = np.zeros(self.size, np.int64)
        self.seen = 0

    @property
    def filled(self) -> int:
        return min(self.seen, self.size)

    def offer(self, x: np.ndarray, y: np.ndarray, arrival: int, rng: np.random.Generator) -> None:
        """Offer one row: the first ``size`` are kept, the i-th (0-based) replaces a uniform random one with
        probability size / (i + 1).

        Shape:
            x: (S + A,); y: (S,)
        """
        i = self.seen
        if i >= self.size:
            i = int(rng.integers(0, self.seen + 1))
        self.seen += 1
        if i < self.size:
            self.x[i], self.y[i], self.arrival[i] = x, y, arrival

    def rows(self, skip: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The rows in arrival order, without those whose arrival lies in [skip[0], skip[1]) (point 8).
        Shape: -> ((k, S + A), (k, S)), k <= filled."""
        arrival = self.arrival[: self.filled]
        order = np.argsort(arrival, kind="stable")
        if skip is not None:
            order = order[(arrival[order] < skip[0]) | (arrival[order] >= skip[1])]
        return self.x[order], self.y[order]

    def state_dict(self) -> dict[str, Any]:
        k = self.filled
        return {"x": self.x[:k].copy(), "y": self.y[:k].copy(), "arrival": self.arrival[:k].copy(),
                "seen": self.seen}

    def check_state(self, path: str, state: Any) -> None:
        """Raise ValueError unless ``state`` is a valid :meth:`state_dict` of a sample of this size."""
        sc.check_keys(path, state, ("x", "y", "arrival", "seen"))
        sc.check_dtypes(path, state, {"x": self.x.dtype, "y": self.y.dtype, "arrival": self.arrival.dtype})
        k = min(sc.check_int(f"{path}.seen", state["seen"], 0), self.size)
        sc.check_array(f"{path}.x", state["x"], "f", (k, self.x.shape[1]), finite=True)
        sc.check_array(f"{path}.y", state["y"], "f", (k, self.y.shape[1]), finite=True)
        sc.check_array(f"{path}.arrival", state["arrival"], "iu", (k,), lo=0)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.seen = int(state["seen"])
        k = self.filled
        self.x[:k], self.y[:k], self.arrival[:k] = state["x"], state["y"], state["arrival"]


class ProbeState:
    """What the task-separated reservoir keeps for ``task_similarity``: the running probe, the side sample
    of every sub-reservoir, and the target of every boundary.

    While a probe runs its offers are held aside, in slots of their own (the buffer's storage has
    ``length`` spare slots), and nothing else in the reservoir moves; the decision places them.

    Args:
        length: rows a probe gathers (point 6 of the module docstring).
        obs_dim, act_dim: S and A.
        seed: the buffer's seed; the side samples draw from ``default_rng((seed, SIDE_STREAM))``.
        alpha: level of the rank-sum test.
        latency: W, the detector's window (point 8): the side rows that arrived in the last W offers before a
            boundary are left out of its test. 0: none.

    Attributes:
        x, y: the probe's inputs (s, a) and targets Δs, the first ``n`` rows filled.
        keys, slots, arrivals: the probe rows' reservoir keys (drawn when offered), storage slots and
            arrival stamps.
        n: rows gathered, 1 <= n < length while ``active``, 0 between probes.
        samples: per sub-reservoir, its :class:`SideSample`.
        targets: per logged boundary, the index of the sub-reservoir that its data went to; -1 for the
            boundary whose probe is still running.

    Shape:
        x: (length, S + A); y: (length, S) float64; keys: (length,) float64; slots, arrivals: (length,) int64
    """

    def __init__(self, length: int, obs_dim: int, act_dim: int, seed: int = 0, alpha: float = ALPHA,
                 latency: int = 0) -> None:
        self.length = int(length)
        self.latency = int(latency)
        self.alpha = float(alpha)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.x = np.zeros((self.length, obs_dim + act_dim))
        self.y = np.zeros((self.length, obs_dim))
        self.keys = np.zeros(self.length, np.float64)
        self.slots = np.zeros(self.length, np.int64)
        self.arrivals = np.zeros(self.length, np.int64)
        self.n = 0
        self.active = False
        self.rng = np.random.default_rng((int(seed), SIDE_STREAM))
        self.side_rows = side_rows(self.length)
        self.samples: list[SideSample] = [self._new_sample()]
        self.targets: list[int] = []

    def _new_sample(self) -> SideSample:
        return SideSample(self.side_rows, self.obs_dim + self.act_dim, self.obs_dim)

    @staticmethod
    def row(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A transition's input (s, a) and target Δs = s' − s in float64. Shape: -> ((S + A,), (S,))."""
        o = np.asarray(obs, np.float64)
        return np.concatenate([o, np.asarray(action, np.float64)]), np.asarray(next_obs, np.float64) - o

    def observe(self, j: int, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, arrival: int) -> None:
        """Offer a transition that went straight to sub-reservoir ``j`` to that one's side sample."""
        x, y = self.row(obs, action, next_obs)
        self.samples[j].offer(x, y, arrival, self.rng)

    def start(self) -> None:
        """Begin a probe (its boundary's target is -1 until the decision)."""
        self.active, self.n = True, 0
        self.targets.append(-1)

    def record(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, key: float, slot: int,
               arrival: int) -> bool:
        """Add one offered transition to the probe; return whether the probe is now complete.

        Shape:
            obs, next_obs: (S,); action: (A,)
        """
        self.x[self.n], self.y[self.n] = self.row(obs, action, next_obs)
        self.keys[self.n], self.slots[self.n], self.arrivals[self.n] = key, slot, arrival
        self.n += 1
        return self.n == self.length

    def decide(self) -> Match:
        """Decide the probe on the rows gathered against every side sample (:func:`choose_match`), without
        the side rows of the last ``latency`` offers before its boundary (point 8)."""
        start = int(self.arrivals[0])
        skip = (start - self.latency, start)
        return choose_match([s.rows(skip) for s in self.samples], self.x[: self.n], self.y[: self.n], self.alpha)

    def finish(self, target: int) -> list[tuple[float, int, int]]:
        """End the probe: its rows join the side sample of ``target`` (a new one when ``target`` is the
        count of samples), the boundary's target is set; return the probe's (key, arrival, slot) in order."""
        if target == len(self.samples):
            self.samples.append(self._new_sample())
        for i in range(self.n):
            self.samples[target].offer(self.x[i], self.y[i], int(self.arrivals[i]), self.rng)
        self.targets[-1] = target
        rows = [(float(self.keys[i]), int(self.arrivals[i]), int(self.slots[i])) for i in range(self.n)]
        self.active, self.n = False, 0
        return rows

    def probe_slots(self) -> np.ndarray:
        """The slots of the probe's rows. Shape: -> (n,) int64."""
        return self.slots[: self.n].copy()

    _KEYS = ("n", "active", "x", "y", "keys", "slots", "arrivals", "samples", "rng", "targets")

    def state_dict(self) -> dict[str, Any]:
        n = self.n
        return {"n": n, "active": self.active, "x": self.x[:n].copy(), "y": self.y[:n].copy(),
                "keys": self.keys[:n].copy(), "slots": self.slots[:n].copy(), "arrivals": self.arrivals[:n].copy(),
                "samples": [s.state_dict() for s in self.samples], "rng": dict(self.rng.bit_generator.state),
                "targets": np.asarray(self.targets, np.int64)}

    def check_state(self, path: str, state: Any, n_boundaries: int, n_subs: int, n_slots: int) -> np.ndarray:
        """Validate a :meth:`state_dict` against the reservoir's boundary count, sub-reservoirs and slots;
        return the probe's slots.

        Raises:
            ValueError: naming the entry.
        """
        sc.check_keys(path, state, self._KEYS)
        dtypes = {name: getattr(self, name).dtype for name in ("x", "y", "keys", "slots", "arrivals")}
        sc.check_dtypes(path, state, dtypes | {"targets": np.dtype(np.int64)})
        if not isinstance(state["active"], (bool, np.bool_)):
            raise ValueError(f"state entry '{path}.active' must be a bool")
        active = bool(state["active"])
        n = sc.check_int(f"{path}.n", state["n"], 1 if active else 0, self.length - 1 if active else 0)
        if active and n_boundaries < 1:
            raise ValueError(f"state entry '{path}.active' is true, but no boundary is logged")
        sc.check_array(f"{path}.x", state["x"], "f", (n, self.obs_dim + self.act_dim), finite=True)
        sc.check_array(f"{path}.y", state["y"], "f", (n, self.obs_dim), finite=True)
        sc.check_array(f"{path}.keys", state["keys"], "f", (n,), finite=True)
        slots = sc.check_array(f"{path}.slots", state["slots"], "iu", (n,), lo=0, hi=n_slots - 1)
        sc.check_array(f"{path}.arrivals", state["arrivals"], "iu", (n,), lo=0)
        samples = state["samples"]
        if not isinstance(samples, list) or len(samples) != n_subs:
            raise ValueError(f"state entry '{path}.samples' must list one side sample per sub-reservoir ({n_subs})")
        for j, sample in enumerate(samples):
            self.samples[0].check_state(f"{path}.samples[{j}]", sample)
        sc.check_bit_generator_state(f"{path}.rng", state["rng"], type(self.rng.bit_generator).__name__)
        targets = sc.check_array(f"{path}.targets", state["targets"], "iu", (n_boundaries,), lo=-1, hi=n_subs - 1)
        undecided = np.flatnonzero(targets == -1)
        if undecided.size and (not active or undecided.tolist() != [n_boundaries - 1]):
            raise ValueError(f"state entry '{path}.targets' may hold -1 only for the last boundary, while its "
                             "probe runs")
        if active and not undecided.size:
            raise ValueError(f"state entry '{path}.targets' must end with -1 while a probe runs")
        return np.asarray(slots, np.int64)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.n, self.active = int(state["n"]), bool(state["active"])
        n = self.n
        self.x[:n], self.y[:n] = state["x"], state["y"]
        self.keys[:n], self.slots[:n], self.arrivals[:n] = state["keys"], state["slots"], state["arrivals"]
        self.samples = [self._new_sample() for _ in state["samples"]]
        for sample, saved in zip(self.samples, state["samples"]):
            sample.load_state_dict(saved)
        self.rng.bit_generator.state = dict(state["rng"])
        self.targets = [int(t) for t in state["targets"]]
