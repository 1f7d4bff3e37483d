#!/usr/bin/env bash
# Download, on a machine with registry access, the wheels that paper/checks/gpu.sh installs on a GPU
# machine whose Python 3.12 has torch, numpy, pandas, pyarrow and seaborn but not gymnasium or MuJoCo.
#
# Usage: bash paper/checks/gpu_wheels.sh [DEST]     (DEST defaults to wheels/, which .gitignore ignores)
#
# Versions are environment.lock's. --no-deps: everything else they need (numpy, cloudpickle, absl-py,
# etils, typing_extensions, pandas, matplotlib, torch) is on that machine already. mujoco is only needed
# for Hopper/Walker2d, stable_baselines3 for the SB3 peer of `bench learner`; gymnasium for everything.
# A wheel of this package is built too (for use without the repository; gpu.sh itself runs lib/ from
# the working tree, so that the code it measures is the code of the checkout).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
DEST="${1:-$ROOT/wheels}"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
[ -x "$PY" ] || PY=python3
mkdir -p "$DEST"
pin() { grep -i "^$1==" "$ROOT/environment.lock" | head -1; }
PKGS=()
for name in gymnasium Farama-Notifications mujoco glfw PyOpenGL stable_baselines3; do
    spec="$(pin "$name")"
    [ -n "$spec" ] || { echo "gpu_wheels.sh: $name is not pinned in environment.lock" >&2; exit 1; }
    PKGS+=("$spec")
done
"$PY" -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d "$DEST" "${PKGS[@]}"
had_build=0; [ -e "$ROOT/build" ] && had_build=1
"$PY" -m pip wheel --no-deps --no-build-isolation -w "$DEST" "$ROOT" >/dev/null
[ "$had_build" = 1 ] || rm -rf "$ROOT/build"  # setuptools' scratch, not part of the checkout
ls -l "$DEST"
du -sh "$DEST"
