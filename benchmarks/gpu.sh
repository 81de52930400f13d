#!/usr/bin/env bash
# W9 and Wgrid on a GPU; writes benchmarks/results/gpu.json and prints the table.
# Needs a CUDA build of JAX: pip install -e ".[bench]" "jax[cuda12]".
set -euo pipefail
cd "$(dirname "$0")/.."
python -c "import jax; print(jax.devices())"
timeout 290 python -m benchmarks --gpu --out benchmarks/results/gpu.json
