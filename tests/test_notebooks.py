"""The manifest and its notebooks: coverage of the paper's ids, notebook hygiene, bad parameters, and a
papermill smoke run of every manifest entry (real runs at the smoke profile, shared with
test_experiment's grid through the session's ``smoke_results`` directory)."""

from __future__ import annotations

import ast
import json
import math
import re
import time

import nbformat
import numpy as np
import pandas as pd
import papermill as pm
import pytest

from curiosity_paper import context, manifest, reproduce

MANIFEST = manifest.load_manifest()
#: SPEC §5.3: the figures and tables that come from data or the code's state.
EXPECTED = [f"fig{i}" for i in (2, 5, 6, 7, 8, *range(10, 26))] + [f"table{i}" for i in range(2, 10)]


def test_every_paper_id_is_in_the_manifest_or_listed_with_a_reason():
    known = set(MANIFEST.ids) | set(MANIFEST.not_reproduced)
    assert set(manifest.PAPER_IDS) <= known, sorted(set(manifest.PAPER_IDS) - known)
    assert all(len(reason) > 30 for reason in MANIFEST.not_reproduced.values())
    for pid in EXPECTED:
        assert pid in MANIFEST.ids or pid == "fig9", pid
    assert "fig9" in MANIFEST.ids or "fig9" in MANIFEST.not_reproduced


def test_manifest_entries_are_well_formed():
    assert len(MANIFEST.ids) == len(set(MANIFEST.ids))
    for art in MANIFEST.artifacts:
        assert art.notebook_path.is_file()
        exts = {o.rsplit(".", 1)[1] for o in art.outputs}
        assert exts == ({"png", "pdf", "csv", "json"} if art.kind == "figure" else {"csv", "md", "json"}), art.id
        params = _parameters(art.notebook_path)
        unknown = set(art.parameters) - set(params)
        assert not unknown, f"{art.id}: parameters {unknown} are not in {art.notebook}'s parameters cell"


def test_manifest_snapshot_times_are_the_caption_times():
    """The composition figures' times live twice: in the manifest (the notebook's parameters) and in
    ``schedules.CAPTION_SNAPSHOT_TIMES`` (the report's claim (c)). They must be the same numbers, and the
    entry's title must print them."""
    from curiosity_replay.tasks.schedules import CAPTION_SNAPSHOT_TIMES

    seen = set()
    for art in MANIFEST.artifacts:
        params = art.parameters
        if "snapshot_times" not in params:
            continue
        key = (params["env"], params["setting"], params.get("schedule_variant", "table4"))
        assert key in CAPTION_SNAPSHOT_TIMES, f"{art.id}: no caption times for {key}"
        assert tuple(params["snapshot_times"]) == CAPTION_SNAPSHOT_TIMES[key], art.id
        printed = [int(t.replace(" ", "")) for t in re.findall(r"\d{1,3}(?: \d{3})*", art.title.split("s = ", 1)[1])]
        assert printed == list(CAPTION_SNAPSHOT_TIMES[key]), f"{art.id}: title {art.title!r}"
        seen.add(key)
    # Every paper setting with caption times has its figure (the as_run keys are the same figures' variants).
    assert seen == {k for k in CAPTION_SNAPSHOT_TIMES if k[2] == "table4"}


def test_load_manifest_rejects_bad_entries(tmp_path):
    bad = tmp_path / "artifacts.toml"
    bad.write_text('[[artifact]]\nid = "fig2"\nkind = "plot"\ntitle = "t"\nnotebook = "rewards.ipynb"\n'
                   'outputs = ["fig2.png"]\n')
    with pytest.raises(ValueError, match="kind 'plot' is not one of"):
        manifest.load_manifest(bad)
    bad.write_text('[[artifact]]\nid = "fig2"\nkind = "figure"\ntitle = "t"\nnotebook = "nope.ipynb"\n'
                   'outputs = ["fig2.png"]\n')
    with pytest.raises(ValueError, match="does not exist"):
        manifest.load_manifest(bad)
    with pytest.raises(ValueError, match="unknown artifact id 'fig99'"):
        MANIFEST.get("fig99")
    with pytest.raises(ValueError, match="not reproduced"):
        MANIFEST.get("fig1")


def _parameters(path) -> dict[str, object]:
    nb = nbformat.read(path, as_version=4)
    cells = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"{path.name}: exactly one cell tagged 'parameters'"
    out = {}
    for node in ast.parse(cells[0].source).body:
        assert isinstance(node, ast.Assign) and len(node.targets) == 1, f"{path.name}: only assignments"
        out[node.targets[0].id] = ast.literal_eval(node.value)  # raises unless the value is a literal
    return out


@pytest.mark.parametrize("path", sorted(manifest.NOTEBOOK_DIR.glob("*.ipynb")), ids=lambda p: p.name)
def test_notebooks_are_stored_without_outputs_and_take_literal_parameters(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None, f"{path.name} has stored outputs"
    params = _parameters(path)
    assert {"artifact_id", "profile", "seeds", "figures", "results", "shipped", "workers"} <= set(params)
    assert any(path.name == a.notebook for a in MANIFEST.artifacts), f"{path.name} is in no manifest entry"


@pytest.mark.parametrize("path", sorted(manifest.NOTEBOOK_DIR.glob("*.ipynb")), ids=lambda p: p.name)
def test_notebooks_start_with_one_library_call_and_default_to_the_librarys_missing(path):
    """The preamble is notebook.start (parameters checked, header printed, ctx / cfg / schedule / labels),
    and a notebook run by hand skips missing runs as make reproduce does (context.DEFAULT_MISSING)."""
    assert _parameters(path)["missing"] == context.DEFAULT_MISSING
    nb = nbformat.read(path, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code" and "parameters" not in c.metadata.get("tags", []))
    assert "notebook.start(artifact_id," in first.source, first.source
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    for derived in ("open_artifact", "views.task_labels(", "= cfg.schedule", "print(f\"{artifact_id}"):
        assert derived not in code, f"{path.name} derives {derived!r} itself; notebook.start gives it"


def test_notebook_start_gives_ctx_cfg_schedule_and_labels_and_prints_the_header(tmp_path, capsys):
    from curiosity_paper import notebook, views

    start = notebook.start("fig12", env="pendulum", setting="frequent", profile="smoke", seeds="0-1",
                           buffers=["fifo", "hrb"], figures=tmp_path, results=tmp_path)
    ctx, cfg, schedule, task_labels = start
    assert (ctx.artifact_id, ctx.seeds, ctx.buffers, ctx.figures_dir) == ("fig12", [0, 1], ["fifo", "hrb"], tmp_path)
    assert cfg is ctx.config and schedule is cfg.schedule and task_labels == views.task_labels(cfg)
    assert start.header == "fig12: pendulum / frequent, profile smoke, seeds [0, 1], buffers ['fifo', 'hrb']"
    assert capsys.readouterr().out == start.header + "\n"
    with pytest.raises(ValueError, match="unknown profile 'huge'"):
        notebook.start("fig12", profile="huge")


@pytest.mark.parametrize(("params", "message"), [
    ({"env": "cartpole"}, r"env must be one of 'pendulum', 'hopper', 'walker2d', 'metaworld'; got 'cartpole'"),
    ({"env": "walker2d", "setting": "sine"}, r"did not run the 'sine' setting for 'walker2d'; walker2d has: prolonged"),
    ({"seeds": "-1"}, r"bad seed spec '-1'.*seeds >= 0"),
    ({"seeds": [0, -2]}, r"seeds must be integers >= 0"),
    ({"profile": "huge"}, r"unknown profile 'huge'; allowed: paper, quick, smoke"),
    ({"panels": [5]}, r"panels must be distinct test-task indices from 0 \(l = 1.0\)"),
])
@pytest.mark.notebook
def test_bad_notebook_parameters_fail_in_the_first_cell_with_what_is_allowed(params, message, tmp_path):
    with pytest.raises(pm.PapermillExecutionError) as info:
        pm.execute_notebook(str(manifest.NOTEBOOK_DIR / "rewards.ipynb"), str(tmp_path / "out.ipynb"),
                            parameters={"figures": str(tmp_path), "results": str(tmp_path), **params},
                            cwd=str(manifest.REPO_DIR), progress_bar=False, kernel_name="python3")
    err = info.value
    assert err.ename == "ValueError"
    assert re.search(message, err.evalue), err.evalue
    source = nbformat.read(manifest.NOTEBOOK_DIR / "rewards.ipynb", as_version=4)
    first_work = next(c for c in source.cells
                      if c.cell_type == "code" and "parameters" not in c.metadata.get("tags", []))
    assert err.source == first_work.source, "the error must come from the first cell after the parameters"
    assert not list(tmp_path.glob("*.png")), "nothing is written before the parameters are checked"


# ------------------------------------------------------------------------------------ smoke runs
@pytest.fixture(scope="module")
def smoke_figures(tmp_path_factory):
    return tmp_path_factory.mktemp("smoke_figures")


@pytest.fixture(scope="module")
def smoke_timing():
    times: dict[str, float] = {}
    start = time.perf_counter()
    yield times
    print(f"\nsmoke reproduction: {len(times)} artifacts in {time.perf_counter() - start:.0f} s "
          f"(slowest: {', '.join(f'{k} {v:.0f} s' for k, v in sorted(times.items(), key=lambda kv: -kv[1])[:3])})")


@pytest.mark.slow
@pytest.mark.parametrize("artifact_id", MANIFEST.ids)
def test_manifest_entry_reproduces_at_the_smoke_profile(artifact_id, smoke_results, smoke_figures, smoke_timing,
                                                        tmp_path_factory):
    shipped = tmp_path_factory.getbasetemp() / "no_shipped_results"  # smoke runs are never shipped
    [result] = reproduce.reproduce([artifact_id], profile="smoke", seeds="0", figures=smoke_figures,
                                   results=smoke_results, shipped=shipped, workers=2, missing="train",
                                   progress=False)
    smoke_timing[artifact_id] = result.seconds
    assert result.status == "ok", result.error
    art = MANIFEST.get(artifact_id)
    for name in art.outputs:
        path = smoke_figures / name
        assert path.is_file() and path.stat().st_size > 0, path
    side = json.loads((smoke_figures / f"{artifact_id}.json").read_text())
    assert side["artifact_id"] == artifact_id and side["profile"] == "smoke" and side["seeds"] == [0]
    assert len(side["config_hash"]) >= 16 and side["commit"]
    if art.needs_runs:
        assert side["runs"] and all(len(r["run_id"]) == 16 for r in side["runs"])
    data = pd.read_csv(smoke_figures / f"{artifact_id}.csv")
    assert len(data) > 0
    numeric = data.select_dtypes(include="number")
    if art.kind == "figure" or art.needs_runs:
        assert not numeric.empty and np.isfinite(numeric.to_numpy(float)).all(), artifact_id
    if art.kind == "figure":
        assert (smoke_figures / f"{artifact_id}.png").read_bytes()[:4] == b"\x89PNG"
        assert (smoke_figures / f"{artifact_id}.pdf").read_bytes()[:4] == b"%PDF"
    if artifact_id.startswith("table") and art.needs_runs:
        assert {"mean", "std", "paper_mean", "paper_std"} <= set(data.columns)
        assert data["paper_mean"].notna().all() and len(data) == 45  # 3 phases x 3 tasks x 5 buffers
    assert math.isfinite(result.seconds)


@pytest.mark.slow
def test_report_reads_the_smoke_runs_and_gives_a_verdict_per_claim(smoke_results, tmp_path, tmp_path_factory):
    from curiosity_paper import report
    from curiosity_paper import verdicts as rules
    from curiosity_replay.algos.buffers import PAPER_BUFFERS
    from curiosity_replay.experiments.sweep import make_jobs, run_sweep

    # In the full suite these runs exist already (test_experiment's grid); alone, this trains them.
    run_sweep(make_jobs("pendulum", "prolonged", PAPER_BUFFERS, [0], "smoke", smoke_results), workers=2,
              progress=False)
    out = tmp_path / "REPRODUCTION.md"
    shipped = tmp_path_factory.getbasetemp() / "no_shipped_results"
    shipped.mkdir(exist_ok=True)
    assert report.main(["--profile", "smoke", "--seeds", "0", "--results", str(smoke_results),
                        "--shipped", str(shipped), "--out", str(out)]) == 0
    text = out.read_text()
    verdicts = re.findall(r"^\| \(([a-j])\) .* \| \*\*([^*]+)\*\*(?: \(1 seed reads: [^)]+\))? \|$", text, flags=re.M)
    assert [k for k, _ in verdicts] == list("abcdefgij")
    assert {v for _, v in verdicts} <= {rules.HOLDS, rules.FAILS, rules.UNCLEAR, rules.NOT_RUN}
    assert "## Table 5" in text and "## Table 8" in text
    assert "paper -368.8 ± 205.0" in text and "## Checks against bugs" in text


def test_missing_skip_reports_an_entry_without_runs_as_skipped(tmp_path):
    [result] = reproduce.reproduce(["fig11"], profile="smoke", seeds="0", figures=tmp_path / "fig",
                                   results=tmp_path / "res", shipped=tmp_path / "none", missing="skip",
                                   progress=False)
    assert result.status == "skipped" and "no run exists" in result.error
    assert not (tmp_path / "res").exists() or not any((tmp_path / "res").iterdir()), "nothing was trained"
    with pytest.raises(ValueError, match="missing must be one of train, skip"):
        reproduce.reproduce(["fig11"], profile="smoke", missing="later")


def test_readme_figure_table_lists_every_manifest_entry():
    text = (manifest.REPO_DIR / "README.md").read_text()
    for art in MANIFEST.artifacts:
        assert f"| {art.id} | {art.title} | `notebooks/{art.notebook}` |" in text, art.id
    for pid in MANIFEST.not_reproduced:
        assert f"| {pid} | not reproduced:" in text, pid
