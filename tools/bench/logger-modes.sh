#!/usr/bin/env bash
# The logger per [logger].mode: disk per minute, CPU and peak RSS of one 60 s realtime run of the
# shipped cell (BENCHMARKS.md, "Logger: disk, CPU and memory per mode").
# Usage: tools/bench/logger-modes.sh continuous|flight  (as root, from the workspace root, after
# cargo build --release --workspace)
set -u
MODE=${1:?continuous or flight}
B=/tmp/logger-bench; mkdir -p $B
OUT=$B/run-$MODE; rm -rf $OUT
IPC="--ipc-root /tmp/lb-ipc/ --ipc-prefix lb_"
sed "s/^mode = \"continuous\"/mode = \"$MODE\"/" config/delta-rt.toml > $B/cell.toml
./target/release/deltactl --config $B/cell.toml run --duration 60 --out $OUT $IPC --json > $B/report.json &
sleep 2; L=$(pgrep -P $! -x delta-logger)
[ $MODE = flight ] && (sleep 30; ./target/release/deltactl --config $B/cell.toml snapshot $IPC --dir $OUT) &
while [ -e /proc/$L/stat ]; do T=$(awk '{print $14+$15}' /proc/$L/stat); \
  R=$(awk '/VmHWM/{print $2}' /proc/$L/status); sleep 0.5; done 2>/dev/null
echo "CPU ${T} ticks (1/100 s), peak RSS ${R} KiB"; wait
ls -l $OUT/*.mcap; grep ring_bytes $OUT/delta-logger.log
