#!/usr/bin/env bash
# Instructions per QP of the dense solver on the recorded level QPs of the
# whole-body chains (benches/qp_replay.rs), counted by callgrind: each case
# runs twice, recording only (HQP_REPLAY=0) and recording then replaying
# (HQP_REPLAY=1); the difference over the QP count is the cost of a solve.
# Prints a markdown table with the iterations and the solutions'
# fingerprint (the same fingerprint: the same bits).
#
# With TRACES=<dir>, each case's QPs are read from <dir>/<case>.qp, or
# recorded there by the first run: a second build then replays the very
# QPs the first one recorded (a change that rounds differently also
# changes the closed loop that records them).
#
#   benches/qp_replay.sh                 # every case
#   TRACES=/tmp/traces benches/qp_replay.sh chain_48dof_4_levels_conflicting
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "needs valgrind (apt-get install valgrind)" >&2; exit 1; }
bin=$(cargo bench --features qp-trace --bench qp_replay --no-run 2>&1 | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "could not build the qp_replay bench" >&2; exit 1; }
if [ $# -eq 0 ]; then
  mapfile -t cases < <(HQP_REPLAY_CASE=list "$bin")
else
  cases=("$@")
fi
trace() { # trace CASE -> the trace file's variable, if TRACES is set
  if [ -n "${TRACES:-}" ]; then mkdir -p "$TRACES"; echo "HQP_REPLAY_TRACE=$TRACES/$1.qp"; else echo "HQP_REPLAY_TRACE_UNSET=1"; fi
}
count() { # count CASE REPLAY -> instructions
  env "$(trace "$1")" HQP_REPLAY_CASE=$1 HQP_REPLAY=$2 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
    "$bin" 2>&1 | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
echo "| case | QPs | iterations | instructions per QP | fingerprint |"
echo "|---|---|---|---|---|"
for c in "${cases[@]}"; do
  read -r qps _ iterations _ _ _ fingerprint < <(env "$(trace "$c")" HQP_REPLAY_CASE=$c HQP_REPLAY=1 "$bin")
  i0=$(count "$c" 0)
  i1=$(count "$c" 1)
  echo "| $c | $qps | ${iterations%,} | $(( (i1 - i0) / qps )) | $fingerprint |"
done
