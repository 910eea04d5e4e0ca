#!/usr/bin/env bash
# On a machine with a real GPU (Vulkan), in one go and in under 10 minutes:
#   1. builds the release binary and the detect bench;
#   2. renders a short default scene (4 cameras, 720p30, GPU_SCENE_SECONDS,
#      default 5 s) and checks that the GPU backend writes exactly the pose
#      file the CPU backend writes;
#   3. prints the detect bench (1, 4, 8, 16 cameras at 720p; CPU and GPU);
#   4. prints `nadir bench` with --backend gpu and --backend cpu, side by
#      side on the same scene.
# It installs nothing: run `make setup` first where the FFmpeg and Vulkan
# packages are missing. On a machine whose only adapter is lavapipe it runs
# too (the GPU backend is then lavapipe), which is how it is tested.
#
#   benches/gpu_device.sh            everything
#   GPU_QUICK=1 benches/gpu_device.sh    shorter criterion runs
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$PWD/target}"
scene="${GPU_SCENE:-$target/gpu-scene}"
seconds="${GPU_SCENE_SECONDS:-5}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nadir-runtime-$(id -u)}"
mkdir -p -m 0700 "$XDG_RUNTIME_DIR"

step() { printf '\n== %s (%s)\n' "$1" "$(date +%T)"; }

step "build"
cargo build --release --locked --bin nadir
cargo bench --locked --bench detect --no-run
nadir="$target/release/nadir"

adapter_log="$(mktemp)"

step "scene: the default scene, $seconds s"
if [ ! -f "$scene/rig.json" ]; then
  "$nadir" sim --default --duration "$seconds" "$scene"
fi
"$nadir" calibrate "$scene/rig.json" >/dev/null

step "GPU == CPU on the default scene"
RUST_LOG=info "$nadir" run "$scene/rig.json" --backend gpu --quiet --out "$scene/gpu.jsonl" 2>"$adapter_log"
grep -m1 "detection backend" "$adapter_log" || true
"$nadir" run "$scene/rig.json" --backend cpu --quiet --out "$scene/cpu.jsonl" 2>/dev/null
if cmp -s "$scene/gpu.jsonl" "$scene/cpu.jsonl"; then
  echo "identical: $(wc -l <"$scene/cpu.jsonl") pose lines"
else
  echo "DIFFERENT: the GPU backend's poses differ from the CPU backend's" >&2
  diff <(head -n 20 "$scene/gpu.jsonl") <(head -n 20 "$scene/cpu.jsonl") >&2 || true
  exit 1
fi

step "detect bench, 720p, 1 to 16 cameras"
if [ -n "${GPU_QUICK:-}" ]; then
  cargo bench --locked --bench detect -- --warm-up-time 1 --measurement-time 2 2>&1 | grep -E '^detect|time:'
else
  cargo bench --locked --bench detect 2>&1 | grep -E '^detect|time:'
fi

step "nadir bench, --backend gpu and --backend cpu"
"$nadir" bench "$scene" --rounds 3 --backend gpu 2>/dev/null | sed 's/^/gpu: /'
"$nadir" bench "$scene" --rounds 3 --backend cpu 2>/dev/null | sed 's/^/cpu: /'
rm -f "$adapter_log"
step "done"
