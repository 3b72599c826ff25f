#!/usr/bin/env bash
# Schemathesis 4.x against the OpenAPI document the service serves, with every check, on a
# seeded database (a satellite, a sensor, telemetry, an ephemeris, a job and the version it
# produced). Starts the service itself on a free port and stops it at the end.
#
#   pip install 'schemathesis>=4,<5'
#   scripts/schemathesis.sh [extra st run options, e.g. --max-examples 50]
#
# Environment: MAGCAL_BIN (default target/release/magcal, built when missing), SEED (default 1).
# Configuration: scripts/schemathesis.toml and scripts/schemathesis-seeded.toml (what each
# run covers, and why 422 answers schema-valid but unusable data); hooks: scripts/schemathesis_hooks.py (NDJSON bodies). The report (JUnit XML
# and the NDJSON events) goes to schemathesis-report/. Not part of `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MAGCAL_BIN:-target/release/magcal}
[ -x "$BIN" ] || cargo build --release
command -v st >/dev/null || { echo "schemathesis is not installed: pip install 'schemathesis>=4,<5'" >&2; exit 2; }

WORK=$(mktemp -d)
PID=
cleanup() {
  if [ -n "$PID" ]; then kill -TERM "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT
DB=$WORK/magcal.db
TOKEN=$("$BIN" token create --name schemathesis --role admin --database "$DB" 2>/dev/null)
RUST_LOG=warn "$BIN" serve --listen 127.0.0.1:0 --database "$DB" --workers 1 2>"$WORK/serve.log" &
PID=$!
for _ in $(seq 1 100); do
  ADDR=$(sed -n 's|^magcal: listening on http://\([^ ]*\).*|\1|p' "$WORK/serve.log")
  [ -n "$ADDR" ] && break
  sleep 0.1
done
[ -n "$ADDR" ] || { cat "$WORK/serve.log" >&2; exit 1; }
ROOT=http://$ADDR
API=$ROOT/api/v1
AUTH="Authorization: Bearer $TOKEN"
call() { curl -sS --fail-with-body -H "$AUTH" "$@"; echo; }

# Seed: the example pass (data/examples/pass), calibrated once.
call -X POST "$API/satellites" -H 'content-type: application/json' -d '{"id":"sim-1","name":"Simulated pass"}'
call -X POST "$API/satellites/sim-1/sensors" -H 'content-type: application/json' -d '{"id":"mag-1","noise_sigma_nt":300}'
call -X POST "$API/satellites/sim-1/sensors/mag-1/telemetry" -H 'content-type: text/csv' --data-binary @data/examples/pass/telemetry.csv
call -X POST "$API/satellites/sim-1/ephemerides" -H 'content-type: text/plain' --data-binary @data/examples/pass/orbit.oem
JOB=$(call -X POST "$API/jobs" -H 'content-type: application/json' \
  -d '{"satellite":"sim-1","sensor":"mag-1","start":"2026-06-01T00:00:00Z","end":"2026-06-01T02:00:01Z"}' |
  sed -n 's|.*"id":"\([^"]*\)".*|\1|p')
for _ in $(seq 1 300); do
  STATUS=$(call "$API/jobs/$JOB" | sed -n 's|.*"status":"\([a-z]*\)".*|\1|p')
  [ "$STATUS" = succeeded ] && break
  [ "$STATUS" = failed ] && { echo "seed job failed" >&2; exit 1; }
  sleep 0.2
done
[ "$STATUS" = succeeded ] || { echo "seed job still $STATUS" >&2; exit 1; }
call -X POST "$API/schedules" -H 'content-type: application/json' \
  -d '{"satellite":"sim-1","sensor":"mag-1","cron":"0 3 * * *","window_s":86400}' >/dev/null

# Two runs: every mode with generated ids, then positive data on the seeded satellite and
# sensor. Every check is on (schemathesis' default; `--checks all` is not passed because a check
# named on the command line would override the per-operation settings of the configuration).
# The exit code is non-zero if either run found a failure.
run() {
  local config=$1; shift
  SCHEMATHESIS_HOOKS=scripts.schemathesis_hooks st --config-file "$config" run "$ROOT/openapi.json" \
    --url "$ROOT" \
    --header "$AUTH" \
    --seed "${SEED:-1}" \
    --workers 1 \
    --request-timeout 60 \
    --report junit,ndjson \
    --report-dir schemathesis-report \
    "$@"
}
STATUS=0
echo "== run 1: all modes, generated ids (scripts/schemathesis.toml)"
run scripts/schemathesis.toml "$@" || STATUS=1
echo "== run 2: positive data on the seeded sensor (scripts/schemathesis-seeded.toml)"
run scripts/schemathesis-seeded.toml --mode positive "$@" || STATUS=1
exit $STATUS
