#!/usr/bin/env bash
# The speed benchmarks on a CUDA device in one call (a few minutes): step times against the reference
# and the floor, bf16's speed and error on the released FluidFall checkpoint, and scaling to 100
# thousand particles. Tables and the figure go to <out>; nothing in docs/ is touched.
#
#     bash benchmarks/gpu.sh <reference dir with data_<Env> and checkpoints/> [out dir]
#
# DEVICE=cpu SCALING="1000 3000" STEPS=2 runs the same script on a CPU, small (a check of the script).
set -euo pipefail
device=${DEVICE:-cuda}
scaling=${SCALING:-1000 3000 10000 30000 100000}
steps=${STEPS:-10}
cd "$(dirname "$0")/.."
reference=${1:?usage: bash benchmarks/gpu.sh <reference dir> [out dir]}
out=${2:-outputs/gpu}
data="$out/flex-data"
mkdir -p "$out"
if [ "$device" != cpu ]; then nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/device.txt"; fi
for env in fluidfall boxbath fluidshake ricegrip; do
  name=$(python -c "from omegaconf import OmegaConf; print(OmegaConf.load('conf/env/$env.yaml').original_layout.name)")
  python -m dpi.import_flex src="$reference/data_$name" env="$env" out="$data" hydra.run.dir="$out/import" \
    "regroup={train: {from: valid, rollouts: [0, 1]}, valid: {from: valid, rollouts: [2]}}" > /dev/null
done
python benchmarks/step_speed.py --data "$data" --device "$device" --threads 1 --steps "$steps" --out "$out/results.md"
python benchmarks/precision.py --reference "$reference" --device "$device" --out "$out/results.md"
# shellcheck disable=SC2086
python benchmarks/scaling.py --device "$device" --particles $scaling --out "$out/results.md" --figure "$out/scaling.png"
echo "results: $out/results.md, $out/scaling.png"
