"""The package installs from its wheel and works outside the repository.

Builds the wheel (``pip wheel --no-deps --no-build-isolation``), installs it as ``"<wheel>[sb3,experiments]"``
(the SB3 adapter and the run machinery; pip checks that those extras' requirements are met) with
``--no-index`` into a fresh virtual environment whose only other path is the current environment's
site-packages (for the dependencies: no registry needed; a path line in a .pth does not run that
directory's own .pth files, so an editable install of the checkout there is invisible), and runs the
``curiosity-replay`` console script and the README's Stable-Baselines3 example (with its
``CuriosityLogCallback``) from a temporary directory, with neither the repository on the path nor as the
working directory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from tests.test_sb3 import readme_example

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.integration


def _clean_env(tmp: Path) -> dict[str, str]:
    """The environment of a user outside the checkout: no PYTHONPATH, no paper-dir or results override."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "CURIOSITY_REPLAY_PAPER_DIR", "CURIOSITY_REPLAY_RESULTS_DIR", "VIRTUAL_ENV")}
    env.update(HOME=str(tmp), CURIOSITY_REPLAY_NO_PROGRESS="1")
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv dir, wheel path, working directory outside the repository)."""
    tmp = tmp_path_factory.mktemp("wheel")
    wheels = tmp / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                            "-w", str(wheels), str(REPO)], capture_output=True, text=True, cwd=tmp,
                           env=_clean_env(tmp))
    assert build.returncode == 0, build.stdout + build.stderr
    [wheel] = wheels.glob("curiosity_replay-*.whl")
    target = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(target)
    py = target / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # The dependencies: the site-packages this test runs in (pinned by environment.lock), not the package.
    (Path(site) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-index", "-q",
                              f"{wheel}[sb3,experiments]"], capture_output=True, text=True, cwd=tmp,
                             env=_clean_env(tmp))
    assert install.returncode == 0, install.stdout + install.stderr  # pip also checks the declared dependencies
    work = tmp / "elsewhere"
    work.mkdir()
    return target, wheel, work


def test_wheel_carries_every_package_and_the_paper_data(installed):
    _, wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = {str(p.parent.relative_to(REPO / "lib")) for p in (REPO / "lib").rglob("__init__.py")}
    missing = sorted(p for p in packages if f"{p}/__init__.py" not in names)
    assert not missing, f"packages not in the wheel (list them in pyproject.toml [tool.setuptools] packages): {missing}"
    for rel in ("artifacts.toml", "hyperparams/table2_prolonged.toml", "profiles/quick.toml", "profiles/smoke.toml",
                "reported/table5_pendulum_prolonged.csv"):
        assert f"curiosity_replay/_paper/{rel}" in names, rel
    assert not any(n.startswith("curiosity_replay/_paper/results/") for n in names), "shipped runs stay out"
    assert any(n.endswith("licenses/LICENSE") for n in names)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "curiosity-replay = curiosity_paper.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_installed_package_comes_from_the_wheel_and_finds_its_paper_data(installed):
    target, _, work = installed
    out = subprocess.run([str(target / "bin" / "python"), "-c",
                          "import curiosity_replay.paths as p; print(p.__file__); print(p.paper_dir()); "
                          "print(p.source_checkout()); print(p.results_dir())"],
                         capture_output=True, text=True, cwd=work, env=_clean_env(work))
    assert out.returncode == 0, out.stderr
    module, paper, checkout, results = out.stdout.split("\n")[:4]
    assert Path(module).is_relative_to(target) and not Path(module).is_relative_to(REPO), module
    assert Path(paper).is_relative_to(target) and paper.endswith("curiosity_replay/_paper"), paper
    assert checkout == "None" and Path(results) == work / "results"


def test_console_script_runs_a_smoke_run_from_another_directory(installed):
    target, _, work = installed
    results = work / "my_results"
    script = target / "bin" / "curiosity-replay"
    out = subprocess.run([str(script), "run", "--env", "pendulum", "--setting", "prolonged", "--buffer", "fifo",
                          "--seed", "0", "--profile", "smoke", "--results", str(results)],
                         capture_output=True, text=True, cwd=work, env=_clean_env(work), timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    [meta_path] = results.glob("*/run.json")
    meta = json.loads(meta_path.read_text())
    assert meta["profile"] == "smoke" and meta["env"] == "pendulum" and meta["config"]["total_steps"] == 1200
    assert (meta_path.parent / "eval.parquet").is_file()
    listing = subprocess.run([str(script), "reproduce", "--list"], capture_output=True, text=True, cwd=work,
                             env=_clean_env(work))
    assert listing.returncode == 0 and "fig10" in listing.stdout, listing.stderr
    helptext = subprocess.run([str(script), "run", "--help"], capture_output=True, text=True, cwd=work,
                              env=_clean_env(work))
    # The default results folder when installed: results/ under the working directory (argparse wraps lines).
    assert helptext.returncode == 0 and str(work / "results") in "".join(helptext.stdout.split())



#: Around the README example: count the callback's records, and say where the adapter was imported from.
_BEFORE = """
import curiosity_replay.integrations.sb3 as _adapter
_records = []
_record = _adapter.CuriosityLogCallback.record
def _counted(self):
    _records.append(self.num_timesteps)
    _record(self)
_adapter.CuriosityLogCallback.record = _counted
"""
_AFTER = """
print("FROM", _adapter.__file__)
print("RECORDS", _records)
"""


def test_readme_sb3_example_runs_from_the_installed_wheel(installed):
    target, _, work = installed
    example = work / "readme_sb3.py"
    example.write_text(_BEFORE + readme_example() + _AFTER)
    out = subprocess.run([str(target / "bin" / "python"), str(example)], capture_output=True, text=True, cwd=work,
                         env=_clean_env(work), timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if line.startswith(("FROM ", "RECORDS ")))
    assert Path(lines["FROM"]).is_relative_to(target), lines["FROM"]  # the wheel's adapter, not the checkout's
    # CuriosityLogCallback(every=200) over the first 800 steps, and once more at the end of that training.
    assert json.loads(lines["RECORDS"]) == [200, 400, 600, 800, 800]
    assert (work / "hrbts.pkl").is_file()
