#!/usr/bin/env bash
# Installs the project into the active Python environment (a virtual environment is best).
# Extra arguments go to every pip call, e.g. `bash install.sh --find-links <folder with wheels>`
# to take a prebuilt torch-cluster wheel instead of compiling it (about 20 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")"
pip() { python -m pip "$@"; }

pip install --upgrade "pip>=23" setuptools wheel "$@"
# Pinned first: any looser request would let pip fetch a multi-GB CUDA build.
pip install "torch==2.13.0" "$@"
# torch-cluster compiles against the torch that is installed now, hence no build isolation.
pip install --no-build-isolation "torch-cluster==1.6.3" "$@"
pip install --no-build-isolation -e ".[dev]" "$@"
# hparams_search=<env>: hydra-optuna-sweeper 1.3 pins optuna<3, yet runs on the Optuna 4/5 installed
# above (tests/test_search.py), hence without its dependencies.
pip install --no-deps "hydra-optuna-sweeper==1.3.0" "$@"
python -c "import torch, torch_cluster, torch_geometric, lightning, hydra, h5py, numba; print('installed: torch', torch.__version__, '| torch-cluster', torch_cluster.__version__)"
