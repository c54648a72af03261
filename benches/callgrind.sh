#!/usr/bin/env bash
# Instructions per tick of the whole-body cases (benches/whole_body.rs),
# counted by callgrind: they do not depend on the machine's load, so they
# compare commits on a shared host. Each case runs twice, for 0 and for
# $TICKS ticks; the difference over $TICKS is the cost of a tick (set-up
# cancels out). Prints a markdown table.
#
#   benches/callgrind.sh                 # every case
#   benches/callgrind.sh humanoid_g1 chain_48dof_4_levels_conflicting
#   TICKS=200 benches/callgrind.sh ...   # shorter runs
set -euo pipefail
cd "$(dirname "$0")/.."
TICKS=${TICKS:-500}
command -v valgrind >/dev/null || { echo "needs valgrind (apt-get install valgrind)" >&2; exit 1; }
bin=$(cargo bench --bench whole_body --no-run 2>&1 | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "could not build the whole_body bench" >&2; exit 1; }
if [ $# -eq 0 ]; then
  mapfile -t cases < <(HQP_CALLGRIND_CASE=list "$bin")
else
  cases=("$@")
fi
count() { # count CASE TICKS -> instructions
  HQP_CALLGRIND_CASE=$1 HQP_TICKS=$2 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
    "$bin" 2>&1 | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
echo "| case | instructions per tick |"
echo "|---|---|"
for c in "${cases[@]}"; do
  i0=$(count "$c" 0)
  i1=$(count "$c" "$TICKS")
  echo "| $c | $(( (i1 - i0) / TICKS )) |"
done
