#!/usr/bin/env bash
# FLINT's main job on the embedded defaults, on a fresh machine, with nothing downloaded:
#   1. drive the simulated Husky through a forest (seed 1) and record a rosbag2 log,
#   2. fit the HLTM baseline head on that log's per-pixel labels (the simulator's ground truth
#      stands in for human labels) on the embedded efficientnet_lite0 features,
#   3. record a different forest (seed 2) and run `flint run` on it: costmaps into a rosbag2 MCAP
#      (open it in Foxglove) and overlay + costmap pictures.
set -euo pipefail
cd "$(dirname "$0")/.."
FLINT=${FLINT:-.venv/bin/flint}
OUT=${OUT:-runs/demo}
rm -rf "$OUT"

"$FLINT" sim record world=forest seed=1 duration=40 out="$OUT/train_log"
"$FLINT" hltm fit source.path="$OUT/train_log" out="$OUT/heads/hltm.safetensors" source.every=2
"$FLINT" sim record world=forest seed=2 duration=20 out="$OUT/test_log"
"$FLINT" run +head=hltm head.hltm.checkpoint="$OUT/heads/hltm.safetensors" \
    source.path="$OUT/test_log" sink=[mcap,png] out="$OUT/run"

echo
echo "costmaps (rosbag2 MCAP, open in Foxglove): $OUT/run/costmap_bag"
echo "pictures (overlay | costmap):              $OUT/run/pictures"
