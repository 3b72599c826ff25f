#!/usr/bin/env bash
# Schemathesis 4.x against the OpenAPI document the service serves, with every check, on a
# seeded database (a satellite, a sensor, telemetry, an ephemeris, a job and the version it
# produced). Starts the service itself on a free port and stops it at the end, once per
# database given.
#
#   pip install 'schemathesis>=4,<5'
#   scripts/schemathesis.sh [--database sqlite|postgres://…]… [extra st run options, e.g. --max-examples 50]
#
# --database sqlite (the default) runs on a new SQLite file; --database postgres://USER@HOST:PORT/DB
# on a new database created on that server (with psql; dropped at the end), for example the
# URL `scripts/pg-test-cluster.sh start` prints. Give it twice to run on both backends:
#   scripts/schemathesis.sh --database sqlite --database postgres://postgres@127.0.0.1:55432/postgres
#
# Environment: MAGCAL_BIN (default target/release/magcal, built when missing), SEED (default 1).
# Configuration: scripts/schemathesis.toml and scripts/schemathesis-seeded.toml (what each
# run covers, and why 422 answers schema-valid but unusable data); hooks: scripts/schemathesis_hooks.py (NDJSON bodies). The report (JUnit XML
# and the NDJSON events) goes to schemathesis-report/BACKEND/. Not part of `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MAGCAL_BIN:-target/release/magcal}
[ -x "$BIN" ] || cargo build --release
command -v st >/dev/null || { echo "schemathesis is not installed: pip install 'schemathesis>=4,<5'" >&2; exit 2; }

DATABASES=()
while [ $# -gt 0 ] && [ "$1" = --database ]; do
  [ $# -ge 2 ] || { echo "--database needs a value: sqlite or postgres://…" >&2; exit 2; }
  DATABASES+=("$2")
  shift 2
done
[ ${#DATABASES[@]} -gt 0 ] || DATABASES=(sqlite)

# One run of the whole procedure on database $1 (sqlite or a PostgreSQL server URL); the
# remaining arguments go to `st run`.
on_database() (
local target=$1; shift
WORK=$(mktemp -d)
PID=
PGDB=
cleanup() {
  if [ -n "$PID" ]; then kill -TERM "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; fi
  if [ -n "$PGDB" ]; then psql -q "$target" -c "DROP DATABASE IF EXISTS $PGDB" || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT
case "$target" in
  sqlite)
    BACKEND=sqlite
    DB=$WORK/magcal.db
    ;;
  postgres://*|postgresql://*)
    BACKEND=postgres
    command -v psql >/dev/null || { echo "psql is needed to create the database on $target" >&2; exit 2; }
    PGDB=magcal_schemathesis_$$_$RANDOM
    psql -q "$target" -c "CREATE DATABASE $PGDB"
    DB=${target%/*}/$PGDB
    ;;
  *) echo "--database $target: sqlite or a postgres:// URL" >&2; exit 2 ;;
esac
echo "== schemathesis on $BACKEND"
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
    --report-dir "schemathesis-report/$BACKEND" \
    "$@"
}
STATUS=0
echo "== $BACKEND run 1: all modes, generated ids (scripts/schemathesis.toml)"
run scripts/schemathesis.toml "$@" || STATUS=1
echo "== $BACKEND run 2: positive data on the seeded sensor (scripts/schemathesis-seeded.toml)"
run scripts/schemathesis-seeded.toml --mode positive "$@" || STATUS=1
exit $STATUS
)

STATUS=0
for target in "${DATABASES[@]}"; do
  on_database "$target" "$@" || STATUS=1
done
exit $STATUS
