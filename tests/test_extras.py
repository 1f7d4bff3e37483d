"""The core install is enough for ``import curiosity_replay`` and the buffers; what an extra brings fails, without
it, with an error that names the extra (``pip install "curiosity_replay[<extra>]"``)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

from curiosity_replay.extras import DIST, EXTRA_OF

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

# A fresh interpreter in which every module of an extra is missing, as after `pip install curiosity_replay`.
WITHOUT_EXTRAS = textwrap.dedent("""
    import importlib.abc, json, sys
    BLOCKED = set(json.loads(sys.argv[1]))

    class Missing(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, Missing())
    out = {}
    import numpy as np
    import curiosity_replay
    from curiosity_replay.algos.buffers import BUFFER_NAMES, make_buffer
    for kind in BUFFER_NAMES:
        params = {"n": 20, "k": 50, "m": 1.5} if kind in ("hrbts", "hcb_ts", "oracle") else {}
        buf = make_buffer(kind, 200, 3, 1, seed=0, **params)
        rng = np.random.default_rng(0)
        buf.add(rng.normal(size=(300, 3)), rng.normal(size=(300, 1)), rng.normal(size=300), rng.normal(size=(300, 3)),
                np.zeros(300, bool), task=np.zeros(300, int), step=np.arange(300), curiosity=rng.random(300))
        buf.sample(64)
    env = curiosity_replay.make_env("pendulum", 1.0, seed=0)
    env.reset(seed=0)
    out["loaded"] = sorted({m.split(".")[0] for m in sys.modules} & BLOCKED)
    def error_of(fn):
        try:
            fn()
        except ModuleNotFoundError as err:
            return [type(err).__name__, getattr(err, "extra", None), str(err)]
        return None
    import importlib
    out["sb3"] = error_of(lambda: importlib.import_module("curiosity_replay.integrations.sb3"))
    out["hopper"] = error_of(lambda: curiosity_replay.make_env("hopper", 0.75))
    out["metaworld"] = error_of(lambda: curiosity_replay.make_env("metaworld", 0))
    out["results"] = error_of(lambda: curiosity_replay.ResultsStore)
    out["paper"] = error_of(lambda: importlib.import_module("curiosity_paper"))
    print(json.dumps(out))
""")


def _name(requirement: str) -> str:
    return requirement.split(";")[0].split("[")[0].split("<")[0].split(">")[0].split("=")[0].strip().lower()


def test_the_core_dependencies_are_what_the_import_and_the_buffers_need():
    assert sorted(_name(r) for r in PYPROJECT["dependencies"]) == ["gymnasium", "numpy", "torch"]
    extras = PYPROJECT["optional-dependencies"]
    for module, extra in EXTRA_OF.items():  # the table behind the error messages agrees with pyproject.toml
        names = {_name(r).replace("-", "_") for r in extras[extra]}
        assert module in names, (module, extra, names)
    assert PYPROJECT["name"] == DIST


def test_without_the_extras_the_buffers_work_and_the_rest_names_its_extra():
    blocked = sorted(EXTRA_OF)
    proc = subprocess.run([sys.executable, "-c", WITHOUT_EXTRAS, json.dumps(blocked)], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []
    for key, extra in (("sb3", "sb3"), ("hopper", "mujoco"), ("metaworld", "metaworld"), ("results", "experiments"),
                       ("paper", "paper")):
        kind, named, message = out[key]
        assert kind == "MissingExtraError" and named == extra, (key, out[key])
        assert f'pip install "{DIST}[{extra}]"' in message, message
