#!/usr/bin/env bash
# GPU check of issue 17, for a machine with one NVIDIA GPU and 16 cores whose Python 3.12 has torch
# (CUDA), numpy, pandas, pyarrow and seaborn, but not gymnasium, MuJoCo or Meta-World.
#
#   bash paper/checks/gpu_wheels.sh            # first, where the registries are reachable: fills wheels/
#   bash paper/checks/gpu.sh OUTDIR            # then on the GPU machine, from the repository root
#
# It installs wheels/ into a private folder (no network), then writes to OUTDIR:
#   env.txt                 nvidia-smi, torch and package versions
#   bench_learner.json/.txt `python -m benchmarks learner --device cuda` (ours, ours + 3 curiosity members,
#                           SB3 on cuda)
#   learn_pendulum.json     Pendulum learning check on cuda (curiosity_replay.experiments.learning;
#                           SPEC §3.11 stationary; threshold -250)
#   sweep.log, results/     the paper-profile Pendulum prolonged grid (5 buffers x seeds 0-2) with
#                           `sweep --device cuda --workers 16`, stopped after GPU_SH_SWEEP_S seconds
#                           (default 480); runs checkpoint every 2000 steps, so a later call resumes
#   results.tar.gz          results/ packed (finished runs and checkpoints), to carry or copy back
#   summary.json            what finished, what is left, the wall time of each part
# Finished runs in results/ have the layout of paper/results/ (copy the run folders there).
#
# To resume a grid in a later call: GPU_SH_RESUME=path/to/results.tar.gz bash paper/checks/gpu.sh OUTDIR
# Dry run on a CPU machine (checks the plumbing in about a minute; numbers mean nothing):
#   GPU_SH_DRY_RUN=1 PYTHON=.venv/bin/python bash paper/checks/gpu.sh /tmp/gpu_dry
# (device cpu, smoke profile, 2 workers, 20 s sweep checkpointing every 200 steps, short bench and
# learning check).
set -uo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
OUTDIR="${1:?usage: gpu.sh OUTDIR}"
mkdir -p "$OUTDIR"
OUTDIR="$(cd "$OUTDIR" && pwd)"
PY="${PYTHON:-python3}"
DRY="${GPU_SH_DRY_RUN:-0}"
if [ "$DRY" = 1 ]; then
    DEVICE=cpu; PROFILE=smoke; WORKERS=2; SWEEP_S="${GPU_SH_SWEEP_S:-20}"; SEEDS=0
    BENCH_ARGS=(--steps 6 --rounds 2 --warmup 512 --update-reps 2); LEARN_STEPS=600; EVAL_EVERY=300; CKPT=200
else
    DEVICE=cuda; PROFILE=paper; WORKERS=16; SWEEP_S="${GPU_SH_SWEEP_S:-480}"; SEEDS=0-2
    BENCH_ARGS=(--steps 3000 --rounds 3); LEARN_STEPS=15000; EVAL_EVERY=1000; CKPT=2000
fi
cd "$ROOT"
t_start=$(date +%s)
stamp() { echo "[gpu.sh $(date -u +%H:%M:%S)] $*"; }

# 1. Wheels: into a private target, never over the machine's torch/numpy (--no-deps).
if ! "$PY" -c "import gymnasium" 2>/dev/null; then
    ls wheels/*.whl >/dev/null 2>&1 || { echo "gpu.sh: no wheels/ here; run paper/checks/gpu_wheels.sh first" >&2; exit 1; }
    SITE="${GPU_SH_SITE:-/tmp/curiosity_replay_site}"
    deps=$(ls wheels/*.whl | grep -v '/curiosity_replay-')
    "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" $deps || exit 1
    export PYTHONPATH="$SITE${PYTHONPATH:+:$PYTHONPATH}"
fi
# The checkout's own code first (the paper/ tables are read relative to lib/).
export PYTHONPATH="$ROOT/lib${PYTHONPATH:+:$PYTHONPATH}"
export PYTHONUNBUFFERED=1 CURIOSITY_REPLAY_NO_PROGRESS=1
{
    nvidia-smi 2>&1 || echo "no nvidia-smi"
    "$PY" -c "import torch, gymnasium, sys; print(sys.version); print('torch', torch.__version__, 'cuda', \
torch.version.cuda, 'available', torch.cuda.is_available()); print('gymnasium', gymnasium.__version__); \
print(torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'no GPU')"
    nproc
} >"$OUTDIR/env.txt" 2>&1
stamp "environment: $(tail -2 "$OUTDIR/env.txt" | head -1)"

# 2. bench learner on the device.
t0=$(date +%s)
"$PY" -m benchmarks learner --device "$DEVICE" --json "${BENCH_ARGS[@]}" >"$OUTDIR/bench_learner.json" \
    2>"$OUTDIR/bench_learner.err"
bench_rc=$?
"$PY" - "$OUTDIR/bench_learner.json" >"$OUTDIR/bench_learner.txt" 2>&1 <<'PYEOF'
import json, sys
from benchmarks.learner import table
r = json.load(open(sys.argv[1]))
r = {k: (float("nan") if v is None else v) for k, v in r.items()}
print(table(r))
PYEOF
bench_s=$(( $(date +%s) - t0 )); stamp "bench learner rc=$bench_rc (${bench_s} s)"; cat "$OUTDIR/bench_learner.txt"

# 3. Pendulum learning check on the device (the learning test's threshold and budget).
t0=$(date +%s)
"$PY" - "$DEVICE" "$LEARN_STEPS" "$EVAL_EVERY" >"$OUTDIR/learn_pendulum.json" 2>"$OUTDIR/learn_pendulum.err" <<'PYEOF'
import json, sys
from curiosity_replay.experiments.learning import learn_pendulum
device, steps, every = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
r = learn_pendulum(0, total_steps=steps, action_limit=2.0, eval_every=every, eval_episodes=10, stop_at=-250.0,
                   threads=1, device=device)
r["passed"] = r["reached_at"] is not None
print(json.dumps(r))
PYEOF
learn_rc=$?
learn_s=$(( $(date +%s) - t0 )); stamp "learning check rc=$learn_rc (${learn_s} s): $(cut -c1-300 "$OUTDIR/learn_pendulum.json")"

# 4. As much of the paper-profile Pendulum prolonged grid as fits in SWEEP_S seconds.
mkdir -p "$OUTDIR/results"
if [ -n "${GPU_SH_RESUME:-}" ] && [ -f "$GPU_SH_RESUME" ]; then
    tar xzf "$GPU_SH_RESUME" -C "$OUTDIR" && stamp "resumed from $GPU_SH_RESUME"
fi
t0=$(date +%s)
# timeout signals the whole process group (the pool's workers too); runs keep their last checkpoint.
timeout -s INT -k 30 "$SWEEP_S" "$PY" -m curiosity_replay sweep --env pendulum --setting prolonged --buffers all \
    --seeds "$SEEDS" --profile "$PROFILE" --device "$DEVICE" --workers "$WORKERS" --checkpoint-every "$CKPT" \
    --results "$OUTDIR/results" >"$OUTDIR/sweep.log" 2>&1
sweep_rc=$?
sweep_s=$(( $(date +%s) - t0 )); stamp "sweep rc=$sweep_rc (${sweep_s} s; 124 = stopped at the time limit)"
tail -3 "$OUTDIR/sweep.log"
tar czf "$OUTDIR/results.tar.gz" -C "$OUTDIR" results

# 5. Summary: finished runs, checkpoints left, progress of each.
"$PY" - "$OUTDIR" "$PROFILE" "$SEEDS" "$DEVICE" "$bench_rc" "$learn_rc" "$sweep_rc" "$bench_s" "$learn_s" "$sweep_s" \
    "$(( $(date +%s) - t_start ))" >"$OUTDIR/summary.json" <<'PYEOF'
import json, sys
from pathlib import Path
import torch
from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.experiments.runner import RunSpec
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.sweep import parse_seeds
out, profile, seeds, device = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
rc = dict(zip(("bench", "learn", "sweep"), map(int, sys.argv[5:8])))
secs = dict(zip(("bench", "learn", "sweep", "total"), map(int, sys.argv[8:12])))
store = ResultsStore(out / "results")
runs = []
for buffer in PAPER_BUFFERS:
    for seed in parse_seeds(seeds):
        spec = RunSpec("pendulum", "prolonged", buffer, seed, profile)
        rid, total = spec.run_id(), spec.config().total_steps
        entry = {"label": spec.label(), "run_id": rid, "total_steps": total}
        if store.is_complete(rid):
            meta = store.load(rid).meta
            entry.update(done=True, wall_time_s=meta["wall_time_s"], device=meta["provenance"].get("device"))
        else:
            ckpt = store.checkpoint_dir(rid) / "checkpoint.pt"
            step = int(torch.load(ckpt, weights_only=False, map_location="cpu")["t"]) if ckpt.is_file() else 0
            entry.update(done=False, checkpoint_step=step)
        runs.append(entry)
learn = json.loads((out / "learn_pendulum.json").read_text() or "{}") if (out / "learn_pendulum.json").stat().st_size else {}
print(json.dumps({"device": device, "profile": profile, "rc": rc, "seconds": secs,
                  "runs_done": sum(r["done"] for r in runs), "runs": runs,
                  "learning_check_passed": learn.get("passed")}, indent=1))
PYEOF
stamp "summary: $(grep -c '"done": true' "$OUTDIR/summary.json") of 15 runs done; $OUTDIR/summary.json"
[ "$bench_rc" = 0 ] && [ "$learn_rc" = 0 ]
