#!/usr/bin/env bash
# Runs every fuzz target one after another (one core), SECONDS each (default 600), with
# logs in LOGDIR (default /tmp/fuzz-logs). Usage, from the repository root:
#   bash fuzz/run-all.sh [SECONDS] [TARGET...]
set -u
cd "$(dirname "$0")/.."
secs=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(state_record ply xyz off obj model_import e57 pts csv)
logdir=${LOGDIR:-/tmp/fuzz-logs}
mkdir -p "$logdir"
# Build once, then run the binaries: a source edit mid-campaign does not trigger rebuilds.
cargo +nightly fuzz build || exit 1
bin=fuzz/target/x86_64-unknown-linux-gnu/release
for t in "${targets[@]}"; do
    case $t in
        ply) dict=ply.dict ;;
        model_import) dict=model.dict ;;
        state_record) dict=state.dict ;;
        *) dict=text.dict ;;
    esac
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t" "fuzz/seeds/$t"
    echo "== $t: ${secs}s, log $logdir/$t.log"
    "$bin/$t" -artifact_prefix="fuzz/artifacts/$t/" -max_total_time="$secs" \
        -rss_limit_mb=2048 -timeout=10 -dict="fuzz/dicts/$dict" -print_final_stats=1 \
        "fuzz/corpus/$t" "fuzz/seeds/$t" >"$logdir/$t.log" 2>&1
    echo "   exit $?: $(grep -E 'DONE' "$logdir/$t.log" | tail -n 1)"
done
