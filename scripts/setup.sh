#!/usr/bin/env bash
# Installs what depthfuse needs on a fresh Debian machine: libhdf5 (NYU h5 files) and libtorch
# from the PyPI wheel torch==2.15.0 (the version tch 0.27 expects) in a project-local venv.
# Each step is skipped when already done, so running it again is cheap.
set -euo pipefail
cd "$(dirname "$0")/.."

TORCH_VERSION=2.15.0

if ! dpkg -s libhdf5-dev >/dev/null 2>&1 || ! command -v pkg-config >/dev/null 2>&1; then
    echo "setup: installing libhdf5-dev and pkg-config"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libhdf5-dev pkg-config
fi

if ! .venv/bin/python -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$TORCH_VERSION')" 2>/dev/null; then
    echo "setup: installing torch==$TORCH_VERSION into .venv (about 5 GB, a few minutes)"
    python3 -m venv .venv
    .venv/bin/pip install --quiet --upgrade pip
    .venv/bin/pip install --quiet "torch==$TORCH_VERSION"
fi
echo "setup: ok (torch $(.venv/bin/python -c 'import torch; print(torch.__version__)'), $(pkg-config --modversion hdf5 2>/dev/null || echo 'hdf5 via dpkg'))"
