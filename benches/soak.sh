#!/usr/bin/env bash
# Soak benchmark: the default scene (4 cameras, 12 robots, 20 s at 30 fps)
# played in a loop at full speed for SOAK_SECONDS (default 600), with a
# status line every SOAK_INTERVAL seconds (default 60): frame sets/s and
# decode-to-pose latency p50/p99 over each interval, and resident memory.
# A run that lasts keeps its memory flat and its rate and latency steady:
# compare the first status line with the last.
#
#   benches/soak.sh                     10 minutes
#   SOAK_SECONDS=120 benches/soak.sh    a shorter look
#
# Needs what `make build` needs; the scene is rendered once into
# $SOAK_SCENE (default target/soak-scene).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${SOAK_SECONDS:-600}"
interval="${SOAK_INTERVAL:-60}"
target="${CARGO_TARGET_DIR:-$PWD/target}"
scene="${SOAK_SCENE:-$target/soak-scene}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nadir-runtime-$(id -u)}"
mkdir -p -m 0700 "$XDG_RUNTIME_DIR"

cargo build --release --locked --bin nadir
nadir="$target/release/nadir"
if [ ! -f "$scene/rig.json" ]; then
  "$nadir" sim --default "$scene"
fi
"$nadir" calibrate "$scene/rig.json" >/dev/null

log="$(mktemp)"
echo "soak: $seconds s of the default scene in a loop, status every $interval s"
# SIGINT at the end: the run drains, prints its summary and exits 130.
timeout --preserve-status -s INT "$seconds" "$nadir" run "$scene/rig.json" --loop --quiet \
  --status-interval "$interval" --out /dev/null 2>"$log" || status=$?
status="${status:-0}"
grep -E '^nadir run: status at' "$log" || true
grep -E '^nadir run: [0-9]+ frame sets|decode-to-pose' "$log" || true
if [ "$status" != 130 ]; then
  echo "soak: nadir run exited $status (expected 130, stopped by SIGINT):" >&2
  cat "$log" >&2
  exit 1
fi
first="$(grep -m1 -E '^nadir run: status at' "$log")"
last="$(grep -E '^nadir run: status at' "$log" | tail -n 1)"
echo "first: $first"
echo "last:  $last"
rm -f "$log"
