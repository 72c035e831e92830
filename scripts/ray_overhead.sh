#!/usr/bin/env bash
# Ray's overhead against the local executor on 60 s simulator logs (docs/cluster.md, "Scaling").
#
# Records two 60 s logs (once), then labels them with the four strategies in interleaved rounds,
# so a neighbour's load falls on every variant alike:
#   local           executor=local, threads=1 (what a 1-CPU Ray task gets)
#   standing        a 1-CPU Ray cluster started before the command (`ray start --head`, not
#                   timed), its workers at Ray's default niceness (15)
#   standing_nice0  the same, started with RAY_worker_niceness=0 (the local executor's priority)
#   job             a 1-CPU Ray started by the command itself (executor.local_cpus=1; its
#                   workers at executor.niceness, 0 by default)
# and, with BEFORE=<git revision>, standing and job on that revision's flint/ (unpacked with
# `git archive` into the work folder, put first on PYTHONPATH) as standing_before and
# job_before (that revision left Ray's niceness, 15, everywhere; BEFORE_VARIANTS names others,
# e.g. standing_nice0_before: that revision on a cluster at niceness 0). Every run passes threads=1
# (the driver's own fit on one thread, as local's).
# Each figure is printed with the load average before and after it; every label shard of every
# Ray run is compared byte for byte with the first local run; each round starts one variant
# later than the one before. The timeline of each run (FLINT_TIMELINE, see
# flint/executor/timeline.py) is kept as <workdir>/<run>-<round>.timeline, and its milestones
# (seconds after the driver started) printed under the run's figure.
#
# Usage: [ROUNDS=3] [BEFORE=<rev> [BEFORE_VARIANTS=...]] [VARIANTS="local standing job"] bash scripts/ray_overhead.sh [workdir]
set -u
W=${1:-/tmp/flint-ray-overhead}
ROUNDS=${ROUNDS:-3}
BEFORE=${BEFORE:-}
VARIANTS=${VARIANTS:-local standing standing_nice0 job}
[ -n "$BEFORE" ] && VARIANTS="$VARIANTS ${BEFORE_VARIANTS:-standing_before job_before}"
REPO=$(cd "$(dirname "$0")/.." && pwd)
BIN=$REPO/.venv/bin
export RAY_USAGE_STATS_ENABLED=0
RAY_AUTH_TOKEN=$("$BIN/python" -c "import secrets; print(secrets.token_hex(32))")
export RAY_AUTH_TOKEN # the test cluster's own token (Ray 2.61 clusters use token authentication)
HEAD=127.0.0.2        # loopback; Ray swaps 127.0.0.1 for the machine's address
mkdir -p "$W" && cd "$W" || exit 1
for log in forest:41 meadow:42; do
    [ -d "logs/${log%%:*}_${log##*:}" ] || "$BIN/flint" sim record world="${log%%:*}" seed="${log##*:}" \
        duration=60 camera.width=320 camera.height=170 out="logs/${log%%:*}_${log##*:}" > /dev/null
done
if [ -n "$BEFORE" ]; then
    rm -rf before && mkdir before
    git -C "$REPO" archive "$BEFORE" flint | tar -x -C before
fi
grep -m1 "model name" /proc/cpuinfo
echo "$(nproc) cores; variants: $VARIANTS; $ROUNDS rounds"
COMMON=(data="$W/logs" "strategy=[traj,sam3,stego,hltm]" strategy.stego.method=kmeans
        "backbone.input_size=[256,256]" progress=false log_level=WARNING threads=1)

start_cluster() { # a standing 1-CPU cluster of its own (temp folder, port), for one run
    local pp=$1 tl=$2 nice=$3
    PORT=$((6400 + RANDOM % 500))
    rm -rf "$W/rt" && mkdir -p "$W/rt"
    PYTHONPATH=$pp FLINT_TIMELINE=$tl RAY_worker_niceness=$nice "$BIN/ray" start --block --head --node-ip-address=$HEAD \
        --port=$PORT --num-cpus=1 --include-dashboard=false --disable-usage-stats \
        --temp-dir="$W/rt" > "$W/ray_start.log" 2>&1 &
    RAY_PID=$!
    for _ in $(seq 100); do # until the head answers, then a few seconds for it to settle
        "$BIN/python" -c "import socket; socket.create_connection(('$HEAD', $PORT), 1)" 2> /dev/null && break
        sleep 0.3
    done
    sleep 5
}
stop_cluster() { kill -TERM "$RAY_PID" 2> /dev/null && wait "$RAY_PID"; }

run() { # run <variant> <round>
    local v=$1 r=$2 name="$1-$2" pp="" extra=()
    case $v in
        local) extra=() ;;
        standing*) extra=(executor=ray) ;;
        job*) extra=(executor=ray executor.local_cpus=1) ;;
    esac
    case $v in *_before) pp=$W/before ;; esac
    local tl="$W/$name.timeline"
    rm -rf "$name" "$tl"
    if [[ $v == standing* ]]; then
        start_cluster "$pp" "$tl" "$([[ $v == standing_nice0* ]] && echo 0 || echo 15)"
        extra+=("executor.address=$HEAD:$PORT")
    fi
    local load0 t0 t1 rc
    load0=$(cut -d' ' -f1 /proc/loadavg)
    t0=$(date +%s.%N)
    PYTHONPATH=$pp FLINT_TIMELINE=$tl "$BIN/flint" label "${COMMON[@]}" "${extra[@]}" \
        out="$W/$name" cache="$W/$name/features" > "$name.log" 2>&1
    rc=$?
    t1=$(date +%s.%N)
    [[ $v == standing* ]] && stop_cluster
    printf '%-18s round %s rc=%s %6.1f s  load %s -> %s\n' "$v" "$r" "$rc" \
        "$(echo "$t1 - $t0" | bc)" "$load0" "$(cut -d' ' -f1 /proc/loadavg)"
    [ -s "$tl" ] && "$BIN/python" -c "import sys; from flint.executor.timeline import milestones
print('  ' + ', '.join(f'{k} {v:.2f}' for k, v in milestones(sys.argv[1]).items()))" "$tl"
    [ "$v" = local ] && return
    local n=0
    for f in $(cd local-1 && find labels -name '*.safetensors'); do
        n=$((n + 1))
        cmp -s "local-1/$f" "$name/$f" || echo "  DIFF $f"
    done
    echo "  $n label files compared with local-1"
}
read -r -a V <<< "$VARIANTS"
for r in $(seq "$ROUNDS"); do # each round starts one variant later, so none always goes first
    for i in $(seq 0 $((${#V[@]} - 1))); do run "${V[$(((i + r - 1) % ${#V[@]}))]}" "$r"; done
done
