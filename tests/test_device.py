"""The ``device`` argument of SAC, the curiosity ensemble, the runner and the CLI, tested on a CPU.

CI has no GPU, so these tests check what can be checked without one: ``device="cpu"`` is the default
bit for bit, bad device names and CUDA without a GPU fail early with messages that say what to do,
the pinned hand-over is used only for an accelerator, and the device stays out of the run id but is
recorded in ``run.json``. ``paper/checks/gpu.sh`` exercises the CUDA path where a GPU is available.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from curiosity_replay.algos import nn as nn_module
from curiosity_replay.algos.buffers.storage import Batch
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.nn import parse_device, resolve_device, to_device
from curiosity_replay.algos.sac import SAC, SACConfig
from curiosity_replay.experiments.cli import main as cli_main
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment, RunSpec
from curiosity_replay.experiments.sweep import make_jobs

ROOT = Path(__file__).resolve().parents[1]
NO_CUDA = not torch.cuda.is_available()
SMALL = {"hidden": (16, 16), "batch_size": 32}


def _batch(rng: np.random.Generator, n: int = 32, s: int = 3, a: int = 1) -> Batch:
    return Batch(rng.standard_normal((n, s)).astype(np.float32), rng.uniform(-1, 1, (n, a)).astype(np.float32),
                 rng.standard_normal(n).astype(np.float32), rng.standard_normal((n, s)).astype(np.float32),
                 rng.random(n) < 0.1)


def _states_equal(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, dict):
            if not _states_equal(x, y):
                return False
        elif isinstance(x, torch.Tensor):
            if not torch.equal(x, y):
                return False
        elif isinstance(x, list) and x and isinstance(x[0], torch.Tensor):
            if len(x) != len(y) or not all(torch.equal(p, q) for p, q in zip(x, y)):
                return False
        elif x != y:
            return False
    return True


def test_cpu_device_is_the_default_bit_for_bit() -> None:
    agents = [SAC(3, 1, SACConfig(**SMALL), seed=4), SAC(3, 1, SACConfig(**SMALL, device="cpu"), seed=4)]
    rng = np.random.default_rng(0)
    for _ in range(5):
        batch = _batch(rng)
        losses = [agent.update(batch) for agent in agents]
        assert all(torch.equal(losses[0][k], losses[1][k]) for k in losses[0])
    obs = np.ones(3, np.float32)
    assert np.array_equal(agents[0].act(obs), agents[1].act(obs))
    assert _states_equal(agents[0].state_dict(), agents[1].state_dict())
    assert agents[1].device == torch.device("cpu") and agents[1].noise_generator is agents[1].generator
    assert "noise_generator" not in agents[1].state_dict()  # a CPU checkpoint keeps its old layout


def test_curiosity_cpu_device_is_the_default_bit_for_bit() -> None:
    kw = {"members": 2, "fifo_capacity": 64, "batch_size": 16, "hidden": (16,), "seed": 2}
    ensembles = [CuriosityEnsemble(3, 1, **kw), CuriosityEnsemble(3, 1, **kw, device="cpu")]
    rng = np.random.default_rng(1)
    for _ in range(20):
        o, a, r, n = rng.standard_normal(3), rng.uniform(-1, 1, 1), float(rng.standard_normal()), rng.standard_normal(3)
        scores = [e.score(o, a, r, n) for e in ensembles]
        assert np.array_equal(scores[0], scores[1])
        for e in ensembles:
            e.push(o, a, r, n)
            e.update()
    params = [[p.detach() for net in e.nets.values() for p in net.parameters()] for e in ensembles]
    assert all(torch.equal(p, q) for p, q in zip(*params))


@pytest.mark.parametrize("bad", ["gpu", "tpu0", "mps", "meta", "", 3, None])
def test_bad_device_names_fail_with_a_clear_message(bad: object) -> None:
    with pytest.raises(ValueError, match=r"SACConfig\.device must be a device name such as 'cpu', 'cuda' or 'cuda:0'"):
        SACConfig(device=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="CuriosityEnsemble device"):
        CuriosityEnsemble(3, 1, device=bad)  # type: ignore[arg-type]


def test_device_spellings() -> None:
    assert parse_device("cpu") == torch.device("cpu")
    assert parse_device("cuda:1") == torch.device("cuda", 1)  # spelling only: no GPU needed to parse
    assert SACConfig(device="cuda").device == "cuda"  # a config may name CUDA anywhere; building needs a GPU


@pytest.mark.skipif(not NO_CUDA, reason="checks the message shown where CUDA is missing")
def test_cuda_without_a_gpu_fails_early_and_says_what_to_do() -> None:
    with pytest.raises(ValueError, match=r"device='cuda', but .*--device cpu"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="SACConfig.device='cuda', but"):
        SAC(3, 1, SACConfig(**SMALL, device="cuda"))
    with pytest.raises(ValueError, match="CuriosityEnsemble device='cuda', but"):
        CuriosityEnsemble(3, 1, device="cuda")


def test_pinning_is_skipped_on_cpu_and_used_for_an_accelerator(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int, ...]] = []

    def fake_pin(tensor: torch.Tensor) -> torch.Tensor:
        calls.append(tuple(tensor.shape))
        return tensor

    monkeypatch.setattr(nn_module, "_pinned", fake_pin)  # where to_device looks it up
    agent = SAC(3, 1, SACConfig(**SMALL), seed=0)
    agent.update(_batch(np.random.default_rng(0)))
    agent.act(np.zeros(3, np.float32))
    ens = CuriosityEnsemble(3, 1, members=1, fifo_capacity=16, batch_size=8, hidden=(8,))
    ens.push(np.zeros(3), np.zeros(1), 0.0, np.zeros(3))
    ens.update()
    ens.score(np.zeros(3), np.zeros(1), 0.0, np.zeros(3))
    assert calls == []  # the CPU path hands arrays over without a copy
    host = np.arange(6, dtype=np.float32).reshape(2, 3)
    cpu = to_device(host, torch.device("cpu"))
    assert np.shares_memory(cpu.numpy(), host)
    # The accelerator path: pin, then an asynchronous copy ("meta" stands in for a GPU here).
    out = to_device(host, torch.device("meta"), torch.float32)
    assert calls == [(2, 3)] and out.device.type == "meta" and out.shape == (2, 3)


def test_device_stays_out_of_the_run_id_and_is_recorded(tmp_path: Path) -> None:
    spec = RunSpec("pendulum", "prolonged", "fifo", 0, "smoke")
    exp = Experiment(spec, ResultsStore(tmp_path), device="cpu")
    assert exp.rid == spec.run_id() == Experiment(spec, ResultsStore(tmp_path)).rid
    assert exp.agent.device == torch.device("cpu")
    stored = exp._store()  # an empty run is enough to see what run.json records
    meta = json.loads((Path(stored.path) / "run.json").read_text())
    assert meta["provenance"]["device"] == "cpu"
    assert "device" not in json.dumps(meta["config"])  # nor in the config hash
    jobs = make_jobs("pendulum", "prolonged", ["fifo"], [0], "smoke", tmp_path, device="cpu")
    assert jobs[0].device == "cpu" and jobs[0].spec().run_id() == spec.run_id()


@pytest.mark.skipif(not NO_CUDA, reason="checks the message shown where CUDA is missing")
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_cli_device_cuda_without_a_gpu_is_a_clear_error(command: str, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    argv = [command, "--env", "pendulum", "--setting", "prolonged", "--profile", "smoke", "--results",
            str(tmp_path), "--device", "cuda"]
    argv += ["--buffer", "fifo", "--seed", "0"] if command == "run" else ["--buffers", "fifo", "--seeds", "0"]
    with pytest.raises(SystemExit) as exit_info:
        cli_main(argv)
    assert exit_info.value.code == 2
    assert "error: device='cuda', but" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing started


@pytest.mark.skipif(not NO_CUDA, reason="checks the message shown where CUDA is missing")
def test_bench_learner_device_cuda_without_a_gpu_is_a_clear_error() -> None:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "learner", "--device", "cuda"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "device='cuda', but" in proc.stderr


def test_gpu_script_parses_and_its_dry_run_mode_is_documented() -> None:
    script = ROOT / "paper/checks/gpu.sh"
    subprocess.run(["bash", "-n", str(script)], check=True)
    subprocess.run(["bash", "-n", str(ROOT / "paper/checks/gpu_wheels.sh")], check=True)
    text = script.read_text()
    assert "--device" in text and "GPU_SH_DRY_RUN" in text


def test_gpu_script_imports_resolve_and_its_learning_check_is_the_librarys() -> None:
    """Every ``from X import Y`` of gpu.sh's Python parts names something that exists (a rename that
    forgets the script fails here, not on the GPU machine), and the learning check comes from the library."""
    import importlib
    import re

    text = (ROOT / "paper/checks/gpu.sh").read_text()
    imports = re.findall(r"^from ([\w.]+) import ([\w, ]+)$", text, flags=re.MULTILINE)
    assert ("curiosity_replay.experiments.learning", "learn_pendulum") in imports
    assert not any(module.startswith("benchmarks") and "learn_pendulum" in names for module, names in imports)
    for module, names in imports:
        loaded = importlib.import_module(module)
        for name in names.split(","):
            assert hasattr(loaded, name.strip()), f"gpu.sh imports {name.strip()} from {module}, which lacks it"
