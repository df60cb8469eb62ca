#!/usr/bin/env bash
# GPU (wgpu; lavapipe when no hardware GPU) vs CPU detector throughput on the same cloud.
# Usage: bench/gpu_bench.sh [CLOUD] [MODEL|shipped] [N_PATCHES] [CHUNK]
# Default cloud: bench/work/clouds/fandisk-10k.ply when present, else examples/kitten.ply.
set -euo pipefail
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
cloud="${1:-}"
if [ -z "$cloud" ]; then
  if [ -f bench/work/clouds/fandisk-10k.ply ]; then cloud=bench/work/clouds/fandisk-10k.ply
  else cloud=examples/kitten.ply; fi
fi
shift || true
cargo run --release --quiet --example bench_gpu -- "$cloud" "$@"
