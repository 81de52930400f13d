#!/usr/bin/env bash
# The GPU benchmark, one prepared script (under 5 minutes): W9 smooth, W9 located exact, the
# W9 event path and Wgrid (benchmarks/results/gpu.json), then a 10^6-trajectory grid through
# the chunked runner (benchmarks/results/gpu_grid.json), then 10^6 basins starts at 500 rad/s
# (grid_scale's 16 + 4 revolutions at 256 steps, the time left of the 5 minutes;
# benchmarks/results/gpu_basins.json). Needs a CUDA build of JAX:
#   pip install -e ".[bench]" "jax[cuda12]"
set -euo pipefail
cd "$(dirname "$0")/.."
python -c "import jax; print(jax.devices())"
timeout 200 python -m benchmarks --gpu --out benchmarks/results/gpu.json
timeout 90 python -m benchmarks.grid_scale --points 1000000 --devices 1 --chunk-size 65536 \
    --repeats 1 --out benchmarks/results/gpu_grid.json
timeout $((SECONDS < 285 ? 295 - SECONDS : 10)) python -m benchmarks.basins --starts 1000000 --devices 1 \
    --chunk-size 65536 --n-transient 16 --n-record 4 --no-reference \
    --out benchmarks/results/gpu_basins.json
