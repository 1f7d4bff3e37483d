"""The optional parts of the distribution: which extra installs which module, and the error that names it.

``pip install curiosity_replay`` brings what ``import curiosity_replay`` and the buffers need (numpy, torch,
Gymnasium). The rest comes with extras of ``pyproject.toml`` (``[project.optional-dependencies]``):
``mujoco`` (Hopper, Walker2d), ``metaworld``, ``sb3`` (the Stable-Baselines3 adapter), ``experiments`` (the
runner, sweeps and results store: pandas, pyarrow, scipy, tqdm), ``paper`` (the artifact's figures),
``notebooks`` and ``ray``. Where one is missing, the code that needs it raises :class:`MissingExtraError`
with the ``pip install`` line, instead of a bare ``No module named ...``.
"""

from __future__ import annotations

#: The distribution's name, as ``pip install`` spells it.
DIST = "curiosity_replay"

#: Top-level module -> the extra that installs it.
EXTRA_OF: dict[str, str] = {
    "mujoco": "mujoco",
    "metaworld": "metaworld",
    "packaging": "metaworld",
    "stable_baselines3": "sb3",
    "pandas": "experiments",
    "pyarrow": "experiments",
    "scipy": "experiments",
    "tqdm": "experiments",
    "matplotlib": "paper",
    "seaborn": "paper",
    "papermill": "notebooks",
    "nbformat": "notebooks",
    "ray": "ray",
}


class MissingExtraError(ModuleNotFoundError):
    """An optional dependency is not installed; the message names the extra that installs it.

    A ``ModuleNotFoundError`` (so an ``except ImportError`` still catches it) whose ``name`` is the missing
    module and ``extra`` the extra to install.
    """

    def __init__(self, message: str, *, name: str, extra: str) -> None:
        super().__init__(message, name=name)
        self.extra = extra


def install_hint(extra: str) -> str:
    """``pip install "curiosity_replay[<extra>]"``."""
    return f'pip install "{DIST}[{extra}]"'


def missing_extra(module: str, what: str, extra: str | None = None) -> MissingExtraError:
    """The error for ``what`` needing ``module`` (a top-level name of :data:`EXTRA_OF`, or give ``extra``)."""
    extra = EXTRA_OF[module] if extra is None else extra
    return MissingExtraError(f"{what} needs {module}, which is not installed; install the {extra!r} extra: "
                             f"{install_hint(extra)}", name=module, extra=extra)


def explain(err: ModuleNotFoundError, what: str) -> ModuleNotFoundError:
    """``err`` as a :class:`MissingExtraError` when the missing module belongs to an extra, else ``err`` itself.

    Usage: ``except ModuleNotFoundError as err: raise explain(err, "the SB3 adapter") from err``.
    """
    top = (err.name or "").split(".")[0]
    if isinstance(err, MissingExtraError) or top not in EXTRA_OF:
        return err
    return missing_extra(top, what)
