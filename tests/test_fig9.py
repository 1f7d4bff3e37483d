"""Fig. 9: the Meta-World task images, rendered headless (OSMesa or EGL), or skipped with the reason."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from curiosity_paper import manifest, render, reproduce


@pytest.mark.integration
def test_fig9_renders_three_real_task_images(tmp_path):
    problem = render.offscreen_backend_problem()
    assert problem is None, f"CI installs libosmesa6 (.ci/run); here: {problem}"
    [result] = reproduce.reproduce(["fig9"], profile="smoke", seeds="0", figures=tmp_path, results=tmp_path / "res",
                                   shipped=tmp_path / "none", progress=False, estimate=False)
    assert result.status == "ok", result.error
    import matplotlib.image

    png = matplotlib.image.imread(tmp_path / "fig9.png")
    assert png.ndim == 3 and png.shape[0] > 200 and png[..., :3].std() > 0.1, "the figure is blank"
    stats = pd.read_csv(tmp_path / "fig9.csv")
    assert list(stats["task"]) == ["reach-v3", "button-press-topdown-v3", "push-v3"]
    assert (stats["std"] > 10).all() and (stats["distinct_colours"] > 100).all(), stats
    side = json.loads((tmp_path / "fig9.json").read_text())
    assert side["backend"] in ("osmesa", "egl") and side["artifact_id"] == "fig9"


def test_task_images_differ_and_stats_see_a_blank_image():
    flat = np.zeros((8, 8, 3), np.uint8)
    noisy = np.random.default_rng(0).integers(0, 255, (8, 8, 3), dtype=np.uint8)
    stats = render.image_stats({"blank": flat, "noisy": noisy}).set_index("task")
    assert stats.loc["blank", "std"] == 0 and stats.loc["blank", "distinct_colours"] == 1
    assert stats.loc["noisy", "std"] > 10 and stats.loc["noisy", "distinct_colours"] > 50


def test_fig9_is_skipped_with_the_reason_where_no_backend_renders(monkeypatch, tmp_path):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_try_backend", lambda b: f"{b}: lib{render.LIBRARIES[b][0]} not found")
    render._probe_backends.cache_clear()
    try:
        problem = render.offscreen_backend_problem()
        assert problem is not None and "neither OSMesa nor EGL" in problem and "osmesa: libOSMesa not found" in problem
        assert "apt-get install -y libosmesa6" in problem
        [result] = reproduce.reproduce(["fig9"], profile="smoke", seeds="0", figures=tmp_path,
                                       results=tmp_path / "res", shipped=tmp_path / "none", progress=False)
        assert result.status == "skipped" and result.error == problem
        assert not list(tmp_path.glob("fig9.*")), "nothing is rendered"
        with pytest.raises(RuntimeError, match="neither OSMesa nor EGL"):
            render.render_metaworld_tasks()
    finally:
        render._probe_backends.cache_clear()


def test_manifest_rejects_an_unknown_requirement(tmp_path):
    text = manifest.load_manifest().path.read_text().replace('requires = ["offscreen_gl"]', 'requires = ["gpu"]')
    bad = tmp_path / "artifacts.toml"
    bad.write_text(text)
    with pytest.raises(ValueError, match=r"unknown requires \['gpu'\]; allowed: offscreen_gl"):
        manifest.load_manifest(bad)
