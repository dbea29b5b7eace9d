#!/usr/bin/env bash
# GPU-vs-CPU eigen benchmark for a machine with a real GPU (Vulkan, Metal or DX12):
# builds, then prints one table (163k icosphere and 435k dragon at k = 100/300 on gpu,
# cpu-iterative and cpu; a 1M-vertex torus at k = 300 on gpu and cpu). Needs ../shared
# beside the checkout for the dragon. Budget: about 5 minutes on an H100-class machine.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --benches 2>&1 | tail -1
timeout "${ADF_BENCH_TIMEOUT:-280}" cargo bench --bench gpu -- --with-1m "$@"
