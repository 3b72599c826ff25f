#!/usr/bin/env bash
# Builds the cargo-fuzz targets and runs each one for SECONDS seconds (default 60), then prints
# a table of executions and findings per target.
#
#   fuzz/run-all.sh SECONDS [TARGET...]
#
# Environment:
#   FUZZ_JOBS        targets run at once (default 1)
#   FUZZ_TARGET_DIR  cargo target directory (default fuzz/target)
#   FUZZ_NICE        nice level of the fuzzers (default 19)
#
# Each target starts from its committed seeds (fuzz/seeds/TARGET, never written) and keeps what
# it learns in fuzz/corpus/TARGET. Limits: 2048 MB RSS, 1024 MB per allocation, 10 s per input;
# a crash, leak, timeout or excessive allocation is saved under fuzz/artifacts/TARGET and ends
# that target's run. Logs: fuzz/logs/TARGET.log. Needs the nightly toolchain and cargo-fuzz
# (`cargo install cargo-fuzz`).
set -euo pipefail
cd "$(dirname "$0")"

seconds=${1:-60}
shift || true
jobs=${FUZZ_JOBS:-1}
nice_level=${FUZZ_NICE:-19}
target_dir=${FUZZ_TARGET_DIR:-$PWD/target}

if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi

cargo +nightly fuzz build --target-dir "$target_dir"
bin_dir="$target_dir/$(rustc +nightly -vV | sed -n 's/^host: //p')/release"

mkdir -p logs
run_one() {
    local t=$1
    mkdir -p "corpus/$t" "artifacts/$t"
    nice -n "$nice_level" "$bin_dir/$t" "corpus/$t" "seeds/$t" \
        -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10 \
        -artifact_prefix="artifacts/$t/" -print_final_stats=1 >"logs/$t.log" 2>&1 || true
}
export -f run_one
export seconds nice_level bin_dir
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}'

printf '%-18s %8s %14s %9s  %s\n' target seconds executions findings artifacts
for t in "${targets[@]}"; do
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "logs/$t.log" | tail -1)
    time_s=$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "logs/$t.log" | tail -1)
    found=$(find "artifacts/$t" -type f | wc -l)
    printf '%-18s %8s %14s %9s  %s\n' "$t" "${time_s:-?}" "${execs:-?}" "$found" \
        "$(find "artifacts/$t" -type f -printf '%f ' 2>/dev/null)"
done
