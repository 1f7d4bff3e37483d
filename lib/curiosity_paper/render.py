"""Headless MuJoCo rendering: which offscreen OpenGL backend works here, and the Meta-World task images (Fig. 9).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, so every render
runs in a child process with the backend set (a notebook kernel or a test may have imported mujoco
already). The backends tried, in order: ``$MUJOCO_GL`` if set, else ``osmesa`` (software, Debian's
``libosmesa6``) and ``egl`` (a GPU driver's EGL). Where neither works, :func:`offscreen_backend_problem`
says why, and ``make reproduce`` reports Fig. 9 as skipped with that reason.

The images come from the same environments the runs train on
(:class:`~curiosity_replay.tasks.envs.NonStationaryMetaWorld`, the three tasks of the paper's Meta-World
setting, SPEC §2 j, §4.3), right after ``reset``.
"""

from __future__ import annotations

import argparse
import ctypes.util
import functools
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from curiosity_replay.tasks.envs import METAWORLD_TASKS, make_env

BACKENDS = ("osmesa", "egl")
#: The shared library each backend loads (ctypes.util.find_library names) and the Debian package with it.
LIBRARIES = {"osmesa": ("OSMesa", "libosmesa6"), "egl": ("EGL", "libegl1")}
OSMESA_HINT = "install OSMesa for headless MuJoCo rendering (Fig. 9): apt-get update && apt-get install -y libosmesa6"

_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><light pos="0 0 1"/><geom size=".1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
print(float(r.render().std()))
"""


def _backend_env(backend: str) -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}


def _try_backend(backend: str) -> str | None:
    """``None`` when MuJoCo renders a tiny scene with ``backend`` in a child process, else why not."""
    lib, package = LIBRARIES.get(backend, (None, None))
    if lib is not None and ctypes.util.find_library(lib) is None:
        return f"{backend}: lib{lib} not found (Debian: apt-get install -y {package})"
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120,
                             env=_backend_env(backend))
    except subprocess.TimeoutExpired:
        return f"{backend}: a 16x16 test render did not finish in 120 s"
    if out.returncode:
        last = [line for line in out.stderr.strip().splitlines() if line.strip()][-1:] or ["no message"]
        return f"{backend}: MuJoCo cannot render offscreen ({last[0]})"
    return None


@functools.lru_cache(maxsize=1)
def _probe_backends() -> tuple[str | None, str]:
    candidates = (os.environ["MUJOCO_GL"],) if os.environ.get("MUJOCO_GL") else BACKENDS
    reasons = []
    for backend in candidates:
        reason = _try_backend(backend)
        if reason is None:
            return backend, ""
        reasons.append(reason)
    return None, "; ".join(reasons)


def offscreen_backend() -> str | None:
    """The first backend that renders here (``osmesa`` or ``egl``, or ``$MUJOCO_GL``), else ``None``."""
    return _probe_backends()[0]


def offscreen_backend_problem() -> str | None:
    """``None`` when headless rendering works, else the reason (what failed for each backend, how to fix it)."""
    backend, reasons = _probe_backends()
    if backend is not None:
        return None
    return f"neither OSMesa nor EGL can render offscreen here ({reasons}); {OSMESA_HINT}"


def render_metaworld_tasks(width: int = 480, height: int = 480, seed: int = 0,
                           backend: str | None = None) -> dict[str, np.ndarray]:
    """One RGB image per Meta-World task of the paper, after ``reset``: ``{task name: uint8 (height, width, 3)}``.

    Rendered in a child process with ``MUJOCO_GL=backend`` (default: :func:`offscreen_backend`).

    Raises:
        RuntimeError: no backend renders here (the message says why), or the child process failed.
    """
    backend = backend or offscreen_backend()
    if backend is None:
        raise RuntimeError(offscreen_backend_problem())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "images.npz"
        proc = subprocess.run([sys.executable, "-m", "curiosity_paper.render", "--out", str(out), "--width",
                               str(width), "--height", str(height), "--seed", str(seed)],
                              capture_output=True, text=True, env=_backend_env(backend), timeout=1800)
        if proc.returncode:
            raise RuntimeError(f"rendering the Meta-World tasks with MUJOCO_GL={backend} failed:\n"
                               f"{proc.stderr[-2000:]}")
        with np.load(out) as data:
            return {name: data[name] for name in METAWORLD_TASKS}


def image_stats(images: dict[str, np.ndarray]):
    """One row per image: task, width, height, mean and std of the pixel values, distinct colours (a blank or
    one-colour render has std 0 and 1 colour)."""
    import pandas as pd

    rows = []
    for name, img in images.items():
        pixels = img.reshape(-1, img.shape[-1])
        rows.append({"task": name, "width": img.shape[1], "height": img.shape[0], "mean": float(img.mean()),
                     "std": float(img.std()), "distinct_colours": int(len(np.unique(pixels, axis=0)))})
    return pd.DataFrame(rows)


def plot_task_images(images: dict[str, np.ndarray]):
    """Fig. 9: the task images side by side, titled with the task names. Returns (figure, :func:`image_stats`)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(images), figsize=(3.2 * len(images), 3.5), squeeze=False)
    for ax, (name, img) in zip(axes[0], images.items()):
        ax.imshow(img)
        ax.set_title(name)
        ax.set_axis_off()
    fig.suptitle("Meta-World tasks of the prolonged setting (MuJoCo, headless)")
    fig.tight_layout()
    return fig, image_stats(images)


def _render_here(width: int, height: int, seed: int) -> dict[str, np.ndarray]:
    """In the child: build each task's env with ``render_mode="rgb_array"``, reset, render."""
    images = {}
    for index, name in enumerate(METAWORLD_TASKS):
        env = make_env("metaworld", index, seed=seed, render_mode="rgb_array")
        env.reset()
        inner = env.unwrapped.env if hasattr(env.unwrapped, "env") else env
        renderer = getattr(inner.unwrapped, "mujoco_renderer", None)
        if renderer is not None:  # the size is the renderer's; Meta-World builds it at 480 x 480
            renderer.width, renderer.height = width, height
        images[name] = np.ascontiguousarray(env.render(), dtype=np.uint8)
        env.close()
    return images


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper.render``: render the Meta-World tasks into ``--out`` (an .npz), or with
    ``--check`` only say which offscreen backend renders here. Returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m curiosity_paper.render",
                                     description="Render the paper's Meta-World tasks into an .npz (MUJOCO_GL set).")
    parser.add_argument("--check", action="store_true",
                        help="only say which offscreen backend renders here, or how to install OSMesa (exit 0)")
    parser.add_argument("--out", help="the .npz to write (one array per task)")
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.check:
        backend = offscreen_backend()
        print(f"headless MuJoCo rendering (Fig. 9): MUJOCO_GL={backend}" if backend else
              f"note: Fig. 9 will be skipped: {offscreen_backend_problem()}")
        return 0
    if not args.out:
        parser.error("--out is required (or --check)")
    images: dict[str, Any] = dict(_render_here(args.width, args.height, args.seed))
    np.savez_compressed(args.out, **images)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
