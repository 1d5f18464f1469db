#!/usr/bin/env bash
# The benchmarks for a machine with a GPU, in about 8 minutes on one H100: the 2-D throughput at
# N = 16 000 - 1 024 000 (tiles of the settled 16 000-disc bed, float32, rebuilds every 10 and 100
# steps), a 46-member ensemble of 1 000 discs, and the cost of gradients through whole runs.
#
#   bash benchmarks/gpu.sh prepare        # here, on the CPU: the packings into results/gpu-cache
#   bash benchmarks/gpu.sh run [OUT]      # there: the benchmarks, their output under OUT
#   bash benchmarks/gpu.sh quick [OUT]    # the same at small sizes (a check of the script on a CPU)
#
# The GPU machine needs JAX with its CUDA plugin, numpy, h5py, optax and matplotlib installed, the
# repository (dem_jax is imported from it) and results/gpu-cache carried with it: settling the
# packings there would spend the time the benchmarks need. Each benchmark prints its table and one
# JSON line; the logs go to OUT (default results/gpu).
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-run}"
out="${2:-results/gpu}"
export DEM_JAX_CACHE="$PWD/results/gpu-cache"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1

case "$mode" in
  prepare)
    mkdir -p "$DEM_JAX_CACHE"
    python - <<'EOF'
import sys
sys.path.insert(0, "benchmarks")
from packing import settled_packing
for n in (1000, 4000, 16000):  # the ensemble's, the gradients', the throughput's tile
    settled_packing(n, verbose=False)
    print(f"packing of {n} discs ready")
EOF
    ls -l "$DEM_JAX_CACHE"
    exit 0 ;;
  run)
    tiles=(1 4 16 64); steps=1e8; members=46; grad_n=(1000 4000); grad_steps=(1000 10000) ;;
  quick)
    tiles=(1 2); steps=2e6; members=4; grad_n=(1000); grad_steps=(100) ;;
  *)
    echo "usage: bash benchmarks/gpu.sh prepare | run [OUT] | quick [OUT]" >&2; exit 2 ;;
esac

for n in 1000 4000 16000; do
  if [[ ! -f "$DEM_JAX_CACHE/packing_${n}_0.npz" ]]; then
    echo "no packing of $n discs in $DEM_JAX_CACHE: run 'bash benchmarks/gpu.sh prepare' first and carry it" >&2
    exit 2
  fi
done
mkdir -p "$out"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>/dev/null || echo "no nvidia-smi"
  python -c "import jax; print('jax', jax.__version__, jax.devices())"; } | tee "$out/device.txt"
start=$SECONDS
python benchmarks/throughput.py --n 16000 --tiles "${tiles[@]}" --dtype float32 --rebuild-every 10 100 \
  --particle-steps "$steps" --json 2>&1 | tee "$out/throughput.txt"
echo "throughput: $((SECONDS - start)) s"
python benchmarks/ensemble.py --members "$members" --n 1000 --json 2>&1 | tee "$out/ensemble.txt"
echo "ensemble: $((SECONDS - start)) s"
python benchmarks/gradients.py --n "${grad_n[@]}" --steps "${grad_steps[@]}" --json 2>&1 | tee "$out/gradients.txt"
echo "all: $((SECONDS - start)) s"
