"""Composition on the synthetic Pendulum-prolonged stream against SPEC §6's reference shares.

One transition per step t = 0..149 999, task by Table 2's change points (20 000, 120 000), N = 20 000.
Shares (Task 1, Task 2, Task 3) at s = 120 000 and 150 000 must land within 0.03 of the reference.
Run with ``pytest -s`` to see the printed table.
"""

from __future__ import annotations

import pytest

from curiosity_replay.algos.buffers import make_buffer
from helpers import pendulum_task, push_stream

TOLERANCE = 0.03
SNAPSHOTS = (120_000, 150_000)

# (label, make_buffer name, params, exclude_fifo, reference at 120k, reference at 150k) from SPEC §6.
REFERENCE = [
    ("FIFO whole", "fifo", {}, False, (0, 1, 0), (0, 0, 1)),
    ("HRB non-FIFO", "hrb", {}, True, (0.168, 0.832, 0), (0.134, 0.671, 0.195)),
    ("HRB whole", "hrb", {}, False, (0.16, 0.84, 0), (0.13, 0.635, 0.235)),
    ("MTR 3, beta 0.5", "mtr", {}, False, (0.0, 1.0, 0.0), (0.0, 0.21, 0.79)),
    ("MTR 5, beta 0.5", "mtr", {"n_sub": 5}, False, (0.06, 0.94, 0), (0.0, 0.39, 0.61)),
    ("MTR 20, beta 0.5", "mtr", {"n_sub": 20}, False, (0.016, 0.984, 0), (0.012, 0.137, 0.852)),
    ("MTR 20, beta 0.85", "mtr", {"mtr_variant": "kaplanis"}, False, (0.05, 0.95, 0), (0.025, 0.41, 0.57)),
    ("HRBTS true tasks non-FIFO", "oracle", {}, True, (0.5, 0.5, 0), (1 / 3, 1 / 3, 1 / 3)),
    ("HRBTS true tasks whole", "oracle", {}, False, (0.47, 0.53, 0), (0.32, 0.32, 0.37)),
    ("HRBTS at 20084/120079 non-FIFO", "oracle", {"oracle_boundaries": [20_084, 120_079]}, True,
     (0.5, 0.5, 0), (1 / 3, 1 / 3, 1 / 3)),
]


def run_stream(name: str, params: dict, seed: int = 0):
    buf = make_buffer(name, 20_000, obs_dim=3, act_dim=1, seed=seed, **params)
    shots = {}
    done = 0
    for s in SNAPSHOTS:
        push_stream(buf, done, s, task_of=pendulum_task, chunk=10_000)
        done = s
        shots[s] = {"whole": buf.composition(), "non_fifo": buf.composition(exclude_fifo=True), "buf": buf}
        shots[s]["sizes"] = [h.size for h in buf.long.subs] + [buf.long.residual_size] if name == "oracle" else None
    return shots


@pytest.fixture(scope="module")
def streams():
    keys = {(name, tuple(sorted((k, str(v)) for k, v in params.items()))): (name, params)
            for _, name, params, *_ in REFERENCE}
    return {key: run_stream(name, params) for key, (name, params) in keys.items()}


def shares(comp: dict[int, float]) -> tuple[float, float, float]:
    return tuple(comp.get(task, 0.0) for task in range(3))  # type: ignore[return-value]


def test_composition_matches_spec_reference(streams):
    rows, failures = [], []
    for label, name, params, exclude_fifo, ref120, ref150 in REFERENCE:
        shots = streams[(name, tuple(sorted((k, str(v)) for k, v in params.items())))]
        view = "non_fifo" if exclude_fifo else "whole"
        for s, ref in zip(SNAPSHOTS, (ref120, ref150)):
            got = shares(shots[s][view])
            rows.append(f"{label:32s} s={s:>7,}  ours ({', '.join(f'{g:.3f}' for g in got)})  "
                        f"ref ({', '.join(f'{r:.3f}' for r in ref)})")
            if max(abs(g - r) for g, r in zip(got, ref)) > TOLERANCE:
                failures.append(rows[-1])
    print("\nSynthetic Pendulum-prolonged composition (Task 1, Task 2, Task 3), SPEC §6:\n" + "\n".join(rows))
    assert not failures, "outside ±0.03 of SPEC §6:\n" + "\n".join(failures)


def test_hrbts_sub_reservoir_sizes_match_spec(streams):
    shots = streams[("oracle", ())]
    assert shots[120_000]["sizes"] == [9_500, 9_500, 0]
    assert shots[150_000]["sizes"] == [6_333, 6_333, 6_333, 0]


def test_mtr_max_size_matches_spec():
    assert make_buffer("mtr", 20_000, 3, 1, seed=0).max_size == 19_998
    assert make_buffer("mtr", 20_000, 3, 1, seed=0, n_sub=5).max_size == 20_000
    assert make_buffer("mtr", 20_000, 3, 1, seed=0, n_sub=20).max_size == 20_000


def test_hrbts_residual_right_after_the_second_boundary():
    """SPEC §6: just after the second boundary the residual holds 6 334 items and the total is 19 000."""
    buf = make_buffer("oracle", 20_000, 3, 1, seed=0)
    # The boundary transition (step 120 000) is offered when transition 121 000 arrives.
    push_stream(buf, 0, 121_000, task_of=pendulum_task, chunk=10_000)
    assert len(buf.long.subs) == 2
    push_stream(buf, 121_000, 121_001, task_of=pendulum_task)
    long = buf.long
    assert [h.size for h in long.subs] == [6_333, 6_333, 1]
    # 3 167 moved out of each old sub-reservoir; the boundary transition's insert took one of them.
    assert long.residual_size == 6_334 - 1
    assert long.size == 19_000
