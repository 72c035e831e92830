#!/usr/bin/env bash
# FLINT's main job on the embedded defaults, on a fresh machine, with nothing downloaded:
# the paper's method end to end on simulated drives.
#   1. drive the simulated Husky through a forest and a meadow, recording rosbag2 logs;
#      a first head (hltm, 2 epochs) and its overlay + costmap pictures come within minutes;
#   2. label both drives with traj, sam3 (oracle segmenter: an upper bound), stego and hltm,
#      and draw the label figure;
#   3. train the four heads (the paper's recipe: 20 epochs, AdamW, cosine);
#   4. record an arid drive (the held-out biome), exported in RELLIS-3D layout: zero-shot
#      AUROC / AUPRC / IoU there, and the driven-cost percentile on its log;
#   5. flint run +head=stego on the held-out log into a rosbag2 MCAP (open it in Foxglove);
#   6. the closed loop: each head (and the two bounds) drives a route through a new forest
#      on its own costmap; interventions, autonomy, the longest stretch;
#   7. the report: one HTML page with every table and picture.
set -euo pipefail
cd "$(dirname "$0")/.."
FLINT=${FLINT:-.venv/bin/flint}
OUT=${OUT:-runs/demo}
STRATEGIES=${STRATEGIES:-traj,sam3,stego,hltm}
DURATION=${DURATION:-45}
ARENA_M=${ARENA_M:-100}
rm -rf "$OUT"
start=$(date +%s)
stage() { echo; echo "== [$(( $(date +%s) - start )) s] $*"; }
heads() { local IFS=,; local list=(); for s in $STRATEGIES; do list+=("$OUT/heads/$s.safetensors"); done; echo "[${list[*]}]"; }

stage "1/7 record a forest drive; a first head and its pictures"
"$FLINT" sim record world=forest seed=1 duration="$DURATION" out="$OUT/logs/forest_1"
"$FLINT" label data="[$OUT/logs/forest_1]" strategy=[hltm] out="$OUT/preview_labels" \
    cache="$OUT/features" val_fraction=0
"$FLINT" train strategy=hltm labels="$OUT/preview_labels" out="$OUT/preview/hltm.safetensors" \
    train.epochs=2 validate=false
"$FLINT" run +head=hltm head.hltm.checkpoint="$OUT/preview/hltm.safetensors" \
    source.path="$OUT/logs/forest_1" sink=[png] max_frames=40 out="$OUT/preview/run"
echo "first pictures (preview head, not the result): $OUT/preview/run/pictures"
"$FLINT" sim record world=meadow seed=2 duration="$DURATION" out="$OUT/logs/meadow_2"

stage "2/7 label both drives with $STRATEGIES"
"$FLINT" label data="$OUT/logs" strategy="[$STRATEGIES]" out="$OUT/labels" cache="$OUT/features" \
    figure=150 figure_run=forest_1

stage "3/7 train the heads"
for s in ${STRATEGIES//,/ }; do
    "$FLINT" train strategy="$s" labels="$OUT/labels" out="$OUT/heads/$s.safetensors"
done

stage "4/7 the held-out biome: zero-shot (RELLIS-3D layout) and driven cost"
"$FLINT" sim record world=arid seed=3 duration=30 out="$OUT/test_logs/arid_3" \
    rellis_out="$OUT/rellis" rellis_every=5
# the difficulty baselines: what image rows or a fixed prior map alone score on each held-out biome
"$FLINT" sim audit logs="[$OUT/logs/forest_1,$OUT/logs/meadow_2,$OUT/test_logs/arid_3]" \
    out="$OUT/eval/audit.json" progress=false
"$FLINT" eval zero-shot heads="$(heads)" data="$OUT/rellis" out="$OUT/eval" audit="$OUT/eval/audit.json"
"$FLINT" eval driven-cost heads="$(heads)" data="$OUT/test_logs" out="$OUT/eval"

stage "5/7 flint run +head=stego on the held-out log"
"$FLINT" run +head=stego head.stego.checkpoint="$OUT/heads/stego.safetensors" \
    source.path="$OUT/test_logs/arid_3" sink=[mcap,png] out="$OUT/run"

stage "6/7 the closed loop: every head drives $ARENA_M m of trail in a new forest (seed 5)"
"$FLINT" arena heads="$(heads)" world=forest seed=5 route_m="$ARENA_M" out="$OUT/arena"

stage "7/7 the report"
"$FLINT" report labels="$OUT/labels" heads="$OUT/heads" eval="$OUT/eval" arena="$OUT/arena" \
    pictures="[$(ls "$OUT"/run/pictures/*.png | head -1)]" out="$OUT/report.html" \
    title="FLINT demo - simulated forest and meadow - held-out arid biome"

echo
echo "done in $(( $(date +%s) - start )) s"
echo "report (open in a browser):                $OUT/report.html"
echo "eval.json:                                 $OUT/eval/eval.json"
echo "arena.json:                                $OUT/arena/arena.json"
echo "costmaps (rosbag2 MCAP, open in Foxglove): $OUT/run/costmap_bag"
echo "pictures (overlay | costmap):              $OUT/run/pictures"
