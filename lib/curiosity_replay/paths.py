"""Where the project's files are: the one place that decides it (every other module asks here).

Two ways to run the package, one answer each:

* **From a source checkout** (``make setup``'s editable install, or ``PYTHONPATH=lib``): the package sits at
  ``<repo>/lib/curiosity_replay`` and the repository's own ``paper/`` and ``notebooks/`` are used, so the
  checkout stays the single source of the tables, profiles, manifest and reported numbers. Results go to
  ``<repo>/results/`` and figures to ``<repo>/figures/``, wherever the command is started.
* **Installed from a wheel** (``pip install .``): the wheel carries a copy of ``paper/hyperparams``,
  ``paper/profiles``, ``paper/reported``, ``paper/artifacts.toml`` and ``paper/DEVIATIONS.md`` as the data
  package ``curiosity_replay._paper`` and the notebooks as ``curiosity_replay._notebooks`` (pyproject.toml
  maps those packages onto ``paper/`` and ``notebooks/``; nothing is duplicated in the repository).
  Results go to ``./results/`` and figures to ``./figures/`` under the current working directory. The
  shipped runs (``paper/results/``, 32 MB) are not in the wheel: an installed package trains what it needs.

Overrides, strongest first: the command line (``--paper-dir``, ``--results``), then the environment
variables :data:`PAPER_DIR_ENV` (``CURIOSITY_REPLAY_PAPER_DIR``) and :data:`RESULTS_DIR_ENV`
(``CURIOSITY_REPLAY_RESULTS_DIR``). ``--paper-dir`` sets the variable, so notebooks run by papermill and
sweep workers see the same directory.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that relocates the ``paper/`` directory (hyperparams/, profiles/, artifacts.toml).
PAPER_DIR_ENV = "CURIOSITY_REPLAY_PAPER_DIR"
#: Environment variable that names the default results directory of ``run``, ``sweep`` and ``reproduce``.
RESULTS_DIR_ENV = "CURIOSITY_REPLAY_RESULTS_DIR"

PACKAGE_DIR = Path(__file__).resolve().parent
#: The data packages of an installed wheel (pyproject.toml: [tool.setuptools.package-dir]).
PACKAGED_PAPER_DIR = PACKAGE_DIR / "_paper"
PACKAGED_NOTEBOOK_DIR = PACKAGE_DIR / "_notebooks"


def source_checkout() -> Path | None:
    """The repository root when the package is imported from a source checkout (``lib/curiosity_replay``),
    else ``None`` (an installed wheel). A checkout is recognised by its ``pyproject.toml`` and ``paper/``."""
    root = PACKAGE_DIR.parents[1]
    if PACKAGE_DIR.parent.name == "lib" and (root / "pyproject.toml").is_file() and (root / "paper").is_dir():
        return root
    return None


def base_dir() -> Path:
    """What relative output paths are taken from: the checkout root, or the current working directory."""
    return source_checkout() or Path.cwd()


def paper_dir() -> Path:
    """The ``paper/`` directory: ``$CURIOSITY_REPLAY_PAPER_DIR``, the checkout's ``paper/``, or the wheel's copy.

    Raises:
        FileNotFoundError: the directory chosen does not exist (the message says where it came from and how
            to name another one).
    """
    env = os.environ.get(PAPER_DIR_ENV)
    if env:
        path, origin = Path(env), f"${PAPER_DIR_ENV}"
    elif (root := source_checkout()) is not None:
        path, origin = root / "paper", "the source checkout"
    else:
        path, origin = PACKAGED_PAPER_DIR, "the installed package"
    if not path.is_dir():
        raise FileNotFoundError(f"paper directory {path} (from {origin}) does not exist; set {PAPER_DIR_ENV} "
                                "(or pass --paper-dir) to the directory that holds hyperparams/, profiles/ and "
                                "artifacts.toml")
    return path


def set_paper_dir(path: str | os.PathLike[str]) -> Path:
    """Use ``path`` as the paper directory for this process and its children (``--paper-dir``).

    Raises:
        FileNotFoundError: ``path`` is not a directory holding ``hyperparams/``.
    """
    p = Path(path).expanduser().resolve()
    if not (p / "hyperparams").is_dir():
        raise FileNotFoundError(f"--paper-dir {path}: {p} is not a paper directory (it has no hyperparams/); name "
                                "the folder that holds hyperparams/, profiles/ and artifacts.toml")
    os.environ[PAPER_DIR_ENV] = str(p)
    return p


def notebook_dir() -> Path:
    """The notebooks: the checkout's ``notebooks/`` or the wheel's copy."""
    root = source_checkout()
    return root / "notebooks" if root is not None else PACKAGED_NOTEBOOK_DIR


def results_dir() -> Path:
    """The default local results cache: ``$CURIOSITY_REPLAY_RESULTS_DIR``, else ``results/`` under
    :func:`base_dir` (the checkout root, or the current directory for an installed package)."""
    env = os.environ.get(RESULTS_DIR_ENV)
    return Path(env).expanduser() if env else base_dir() / "results"


def figures_dir() -> Path:
    """The default output directory of figures and tables: ``figures/`` under :func:`base_dir`."""
    return base_dir() / "figures"


def shipped_results_dir() -> Path:
    """The committed compact results (``paper/results/``) that let the figures render without training
    (absent in an installed package: an empty store there)."""
    return paper_dir() / "results"


def resolve(p: str | os.PathLike[str]) -> Path:
    """``p`` itself when absolute, else taken from :func:`base_dir`."""
    path = Path(p).expanduser()
    return path if path.is_absolute() else base_dir() / path


def check_existing_folder(flag: str, path: str | os.PathLike[str]) -> Path:
    """``path`` if it is an existing folder: raise ``ValueError`` naming ``flag`` otherwise. For folders a
    command reads runs from: a mistyped one would read as "no runs yet" and quietly skip every figure."""
    path = Path(path).expanduser()
    if not path.is_dir():
        what = "is a file" if path.exists() else "does not exist"
        raise ValueError(f"{flag} {path}: {what}; pass the folder that holds the runs")
    return path


def check_folder(flag: str, path: str | os.PathLike[str]) -> Path:
    """``path`` if it is, or can be made as, a folder: raise ``ValueError`` naming ``flag`` when it, or the
    nearest of its parents that exists, is not a directory. Commands call it before any work, so that a file
    given for an output folder is refused up front rather than by a traceback after the first result."""
    path = Path(path).expanduser()
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                where = "" if p == path else f" ({p} is a file)"
                raise ValueError(f"{flag} {path}: not a folder{where}; pass a folder")
            break
    return path
