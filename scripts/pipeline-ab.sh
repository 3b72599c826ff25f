#!/usr/bin/env bash
# Compares two builds of magcal on the 10⁶-sample pipeline of `cargo bench --bench cli`, run
# in turn (A, B, A, B, ...) so that both see the same moments of a machine whose speed drifts:
# prints, per build, the best and the mean wall time and CPU time (user + system) of
#   magcal reference --ephemeris orbit.oem --times telemetry.csv | magcal calibrate --input - ARGS
#
# Usage: scripts/pipeline-ab.sh BINARY_A BINARY_B INPUT_DIR [RUNS] [-- CALIBRATE_ARGS...]
# INPUT_DIR holds orbit.oem and telemetry.csv, as `MAGCAL_BENCH_INPUTS=DIR cargo bench --bench
# cli` writes them. Needs GNU time (/usr/bin/time).
set -euo pipefail
a=$1 b=$2 dir=$3 runs=${4:-10}
shift $(( $# < 4 ? $# : 4 ))
[[ ${1:-} == -- ]] && shift
for _ in $(seq "$runs"); do
  for which in A B; do
    bin=$a; [[ $which == B ]] && bin=$b
    /usr/bin/time -f "$which %e %U %S" sh -c \
      "'$bin' reference --ephemeris '$dir/orbit.oem' --times '$dir/telemetry.csv' 2>/dev/null | '$bin' calibrate --input - $* >/dev/null 2>&1" \
      2>&1 | tail -1
  done
done | awk '{n[$1]++; w=$2; c=$3+$4; if (!($1 in bw) || w<bw[$1]) bw[$1]=w; if (!($1 in bc) || c<bc[$1]) bc[$1]=c; sw[$1]+=w; sc[$1]+=c}
  END {for (k in n) printf "%s: wall best %.3f s mean %.3f s; cpu best %.2f s mean %.2f s (%d runs)\n", k, bw[k], sw[k]/n[k], bc[k], sc[k]/n[k], n[k]}' | sort
