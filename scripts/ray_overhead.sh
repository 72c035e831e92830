#!/usr/bin/env bash
# Ray's overhead against the local executor on 60 s simulator logs (docs/cluster.md, "Scaling").
# Records two 60 s logs, labels them with the four strategies locally (one torch thread, what a
# 1-CPU Ray task gets) and through Ray: a standing cluster of 1 and of 2 CPUs (`ray start`, then
# executor.address=auto) and a Ray started for the job; prints each wall time and checks every
# label shard is the local one's bytes.   Usage: bash scripts/ray_overhead.sh [workdir]
set -u
W=${1:-/tmp/flint-ray-overhead}
BIN=$(cd "$(dirname "$0")/.." && pwd)/.venv/bin
export RAY_USAGE_STATS_ENABLED=0
mkdir -p "$W" && cd "$W"
for log in forest:41 meadow:42; do
    [ -d "logs/${log%%:*}_${log##*:}" ] || "$BIN/flint" sim record world="${log%%:*}" seed="${log##*:}" \
        duration=60 camera.width=320 camera.height=170 out="logs/${log%%:*}_${log##*:}" > /dev/null
done
COMMON=(data="$W/logs" "strategy=[traj,sam3,stego,hltm]" strategy.stego.method=kmeans
        "backbone.input_size=[256,256]" progress=false log_level=WARNING)
run() {
    local name=$1; shift
    rm -rf "$name" "${name}_cache"
    local t0 t1; t0=$(date +%s.%N)
    "$BIN/flint" label "${COMMON[@]}" "$@" out="$W/$name" cache="$W/${name}_cache" > "$name.log" 2>&1
    local rc=$?; t1=$(date +%s.%N)
    printf '%-32s rc=%s %6.1f s\n' "$name" "$rc" "$(echo "$t1 - $t0" | bc)"
    [ "$name" = local ] && return
    for f in $(cd local && find labels -name '*.safetensors'); do
        cmp -s "local/$f" "$name/$f" || echo "  DIFF $f"
    done
}
"$BIN/ray" get-auth-token --generate > /dev/null 2>&1 || true
run local threads=1
"$BIN/ray" start --head --num-cpus=1 --include-dashboard=false --disable-usage-stats > /dev/null
run ray_standing_cluster_1cpu executor=ray executor.address=auto
"$BIN/ray" stop > /dev/null
"$BIN/ray" start --head --num-cpus=2 --include-dashboard=false --disable-usage-stats > /dev/null
run ray_standing_cluster_2cpus executor=ray executor.address=auto
"$BIN/ray" stop > /dev/null
run ray_started_for_the_job_1cpu executor=ray executor.local_cpus=1
