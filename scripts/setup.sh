#!/usr/bin/env bash
# One-step setup: system OpenGL/EGL libraries (where missing), .venv with the
# package and its dev extras, then the demo (a few scenes and a contact sheet).
set -euo pipefail
cd "$(dirname "$0")/.."

# Headless OpenGL: Mesa's EGL and GL drivers (llvmpipe on a CPU).
need=()
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libgl1; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
    if command -v apt-get >/dev/null; then
        echo "installing system packages: ${need[*]}"
        SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
    else
        echo "warning: no apt-get; install Mesa's EGL/GL drivers (${need[*]}) by hand" >&2
    fi
fi

# VENV and EXTRAS pick the environment (default: dev tools, Stable-Baselines3 (rl), the Rerun viewer (viz) and
# trimesh for mesh shapes (meshes)): e.g.
# VENV=.venv-blender EXTRAS=dev,blender for the Blender
# backend, whose bpy pins numpy<2 (kept apart, so that the default environment has NumPy 2).
PYTHON="${PYTHON:-python3}"
VENV="${VENV:-.venv}"
EXTRAS="${EXTRAS:-dev,rl,viz,meshes}"
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade pip
# PyTorch first, pinned here only (the package asks for torch>=2.3): this version's CPU build lies
# on the project's machines; elsewhere set TORCH_SPEC to the build you want (e.g. a CUDA one).
step() { echo "setup: $* ($(date +%H:%M:%S))"; }
"$VENV/bin/python" -c "import torch" 2>/dev/null || {
    step "installing ${TORCH_SPEC:-torch==2.13.0} (the CPU build on disk here: seconds; a download elsewhere: minutes)"
    "$VENV/bin/python" -m pip install -q "${TORCH_SPEC:-torch==2.13.0}"
}
step "installing activescene[$EXTRAS] and its dependencies (about a minute on a fresh venv)"
"$VENV/bin/python" -m pip install -q -e ".[$EXTRAS]"
step "installed into $VENV"

if [ "${ACTIVESCENE_SKIP_DEMO:-0}" != "1" ]; then
    "$VENV/bin/activescene" demo --out runs/demo
fi
