#!/usr/bin/env bash
# The grain-parallel schedule on a GPU: one scene of 22,400 grains and 1,024 batched scenes
# of the 175-grain bed, in grain-steps/s, beside one CPU core of the same machine on the
# scene-serial schedule (the ratio the targets of docs/performance.md are stated in).
#
# Not run yet: no GPU has been available. Run it from the repository root after the
# README's set-up, on a CUDA machine. The beds are deposited on the scene-serial schedule
# (a GPU thread a scene would take long): fill the cache on a CPU first and carry it over,
#     TIGRAIN_CACHE=cache tigrain bench --case settled-175 --workers 1 --steps 100 --repeats 1
#     TIGRAIN_CACHE=cache tigrain bench --case scale --grains 175 --steps 100 --repeats 1
# then, on the GPU machine, with the same TIGRAIN_CACHE:
#     OUT=results bash benchmarks/gpu.sh
set -euo pipefail
out=${OUT:-.}
mkdir -p "$out"
steps=${STEPS:-2000}
common=(--json --steps "$steps" --repeats 3)
tigrain bench "${common[@]}" --case settled-175 --workers 1 > "$out/cpu-one-core.json"
tigrain bench "${common[@]}" --case scale --grains 22400 \
    --set solver.arch=cuda --set solver.schedule=grain > "$out/gpu-scale-22400.json"
tigrain bench "${common[@]}" --case settled-175 --workers 1024 --mode batched \
    --set solver.arch=cuda --set solver.schedule=grain > "$out/gpu-batch-1024.json"
python - "$out" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
cpu = json.loads((out / "cpu-one-core.json").read_text())[0]["grain_steps_per_s"]
for name in ("gpu-scale-22400.json", "gpu-batch-1024.json"):
    rec = json.loads((out / name).read_text())[0]
    print(f"{rec['case']:12s} on {rec['arch']}, scenes {rec['n_scenes']:5d}: {rec['grain_steps_per_s'] / 1e6:8.2f} M "
          f"grain-steps/s, {rec['grain_steps_per_s'] / cpu:6.1f} x one CPU core ({cpu / 1e6:.2f} M)")
PY
