"""The manifest ``paper/artifacts.toml``: every figure and table of the paper, its notebook and its outputs.

:func:`load_manifest` reads and checks the file: one entry per figure or table of the paper that comes from
data or from the code's state, naming its notebook, its parameters and its output files, plus the paper ids
that are not reproduced and why. The module also names the artifact's directories (the notebooks, the
figures, the local results cache) and where each profile's outputs go (:func:`profile_figures_dir`).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from curiosity_paper.render import offscreen_backend_problem
from curiosity_replay import paths
from curiosity_replay.experiments.config import paper_dir

#: Relative paths are taken from here: the checkout root, or the working directory of an installed package.
REPO_DIR = paths.base_dir()
NOTEBOOK_DIR = paths.notebook_dir()
FIGURES_DIR = paths.figures_dir()
LOCAL_RESULTS_DIR = paths.results_dir()

#: Every figure and table id of the paper (Figs. 1-25, Tables 2-9; the paper has no Table 1 of data:
#: its Table 1 is the algorithm summary, counted here among the tables not reproduced).
PAPER_IDS: tuple[str, ...] = tuple(f"fig{i}" for i in range(1, 26)) + tuple(f"table{i}" for i in range(1, 10))

ARTIFACT_KINDS = ("figure", "table")
_ENTRY_KEYS = {"id", "kind", "title", "notebook", "parameters", "outputs", "needs_runs", "requires"}


@dataclass(frozen=True)
class Artifact:
    """One manifest entry: a paper figure or table, the notebook that builds it and what it writes.

    ``outputs`` are file names under the figures directory; ``parameters`` are the notebook's
    parameters for this artifact (literals), to which :func:`curiosity_paper.reproduce.reproduce` adds the run-wide ones
    (``artifact_id``, ``profile``, ``seeds``, the directories, ``workers``).
    """

    id: str
    kind: str
    title: str
    notebook: str
    parameters: Mapping[str, Any]
    outputs: tuple[str, ...]
    needs_runs: bool = True
    requires: tuple[str, ...] = ()

    @property
    def notebook_path(self) -> Path:
        return NOTEBOOK_DIR / self.notebook


@dataclass(frozen=True)
class Manifest:
    """Every artifact in build order, and the paper ids that are not reproduced (id -> reason)."""

    artifacts: tuple[Artifact, ...]
    not_reproduced: Mapping[str, str]
    path: Path

    def get(self, artifact_id: str) -> Artifact:
        for art in self.artifacts:
            if art.id == artifact_id:
                return art
        if artifact_id in self.not_reproduced:
            raise ValueError(f"{artifact_id} is not reproduced: {self.not_reproduced[artifact_id]}")
        raise ValueError(f"unknown artifact id {artifact_id!r}; the manifest {self.path} has: {', '.join(self.ids)}")

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.artifacts)

    def select(self, ids: Iterable[str] | None) -> list[Artifact]:
        """The artifacts named by ``ids`` (all when ``None``), in manifest order."""
        if ids is None:
            return list(self.artifacts)
        wanted = [self.get(i).id for i in ids]
        return [a for a in self.artifacts if a.id in wanted]


def load_manifest(path: str | Path | None = None) -> Manifest:
    """Read and validate ``paper/artifacts.toml``.

    Raises:
        ValueError: an entry with a missing or unknown key, a duplicate id, an unknown kind, a notebook
            that does not exist, or an id that is both reproduced and listed as not reproduced.
    """
    path = Path(path) if path is not None else paper_dir() / "artifacts.toml"
    with open(path, "rb") as f:
        data = tomllib.load(f)
    unknown = set(data) - {"artifact", "not_reproduced"}
    if unknown:
        raise ValueError(f"{path}: unknown top-level keys {sorted(unknown)}; allowed: artifact, not_reproduced")
    artifacts: list[Artifact] = []
    for i, entry in enumerate(data.get("artifact", [])):
        where = f"{path}: [[artifact]] #{i + 1} ({entry.get('id', '?')})"
        missing = {"id", "kind", "title", "notebook", "outputs"} - set(entry)
        extra = set(entry) - _ENTRY_KEYS
        if missing or extra:
            raise ValueError(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(extra)}; "
                             f"allowed: {', '.join(sorted(_ENTRY_KEYS))}")
        if entry["kind"] not in ARTIFACT_KINDS:
            raise ValueError(f"{where}: kind {entry['kind']!r} is not one of {ARTIFACT_KINDS}")
        requires = tuple(entry.get("requires", ()))
        unknown_req = sorted(set(requires) - set(REQUIREMENTS))
        if unknown_req:
            raise ValueError(f"{where}: unknown requires {unknown_req}; allowed: {', '.join(REQUIREMENTS)}")
        art = Artifact(entry["id"], entry["kind"], entry["title"], entry["notebook"],
                       dict(entry.get("parameters", {})), tuple(entry["outputs"]), bool(entry.get("needs_runs", True)),
                       requires)
        if not (NOTEBOOK_DIR / art.notebook).is_file():
            raise ValueError(f"{where}: notebook {art.notebook!r} does not exist in {NOTEBOOK_DIR}")
        if any(not o.startswith(art.id + ".") and not o.startswith(art.id + "_") for o in art.outputs):
            raise ValueError(f"{where}: every output must be named after the id, e.g. {art.id}.png")
        artifacts.append(art)
    ids = [a.id for a in artifacts]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ValueError(f"{path}: duplicate artifact ids {dupes}")
    not_reproduced = {str(k): str(v) for k, v in data.get("not_reproduced", {}).items()}
    both = sorted(set(ids) & set(not_reproduced))
    if both:
        raise ValueError(f"{path}: {both} are both in [[artifact]] and in [not_reproduced]")
    return Manifest(tuple(artifacts), not_reproduced, path)


def _requirement_offscreen_gl() -> str | None:
    return offscreen_backend_problem()


#: What a manifest entry may require besides runs (``requires = [...]``): name -> check returning
#: ``None`` when met, else the reason the entry is skipped.
REQUIREMENTS = {"offscreen_gl": _requirement_offscreen_gl}


#: The profile whose artifacts sit directly in ``figures/`` (what the project ships); every other
#: profile's go to ``figures/<profile>/`` so that rendering it never overwrites a shipped file.
FLAT_PROFILE = "quick"


def profile_figures_dir(figures: Path, profile: str) -> Path:
    """Where :func:`curiosity_paper.reproduce.reproduce` writes ``profile``'s artifacts: ``figures`` for
    ``quick``, else ``figures/<profile>``."""
    return figures if profile == FLAT_PROFILE else figures / profile

