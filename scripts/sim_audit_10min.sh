#!/usr/bin/env bash
# What ten-minute simulator drives teach (issue 10's targets): one 600 s log per biome, audited.
# The camera records at 2 Hz (every 5th frame of the default 10 Hz, the audit's own default
# stride), so each log is 1200 frames and the audit reads every one of them.
# One after the other: each recording's render processes use both cores.
#   bash scripts/sim_audit_10min.sh [out_dir]      (about 10-15 min on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
FLINT=${FLINT:-.venv/bin/flint}
OUT=${1:-runs/sim_audit_10min}
mkdir -p "$OUT"
"$FLINT" sim record world=forest seed=1 duration=600 camera.rate_hz=2 out="$OUT/forest_1" overwrite=true
"$FLINT" sim record world=meadow seed=2 duration=600 camera.rate_hz=2 out="$OUT/meadow_2" overwrite=true
"$FLINT" sim record world=arid seed=3 duration=600 camera.rate_hz=2 out="$OUT/arid_3" overwrite=true
"$FLINT" sim audit logs="[$OUT/forest_1,$OUT/meadow_2,$OUT/arid_3]" every=1 progress=false \
    out="$OUT/audit.json"
