#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the test suite, on 127.0.0.1 with trust authentication.
#
#   scripts/pg-test-cluster.sh start [DIR] [PORT]   # prints the URL to set as MAGCAL_TEST_POSTGRES
#   scripts/pg-test-cluster.sh stop [DIR]             # stops it and removes DIR
#   scripts/pg-test-cluster.sh halt [DIR]             # stops it, keeps DIR (start again later)
#
# DIR defaults to /tmp/magcal-pg-test, PORT to 55432. The server refuses to run as root, so
# as root the cluster is created and run as the `postgres` user. Byte-wise collation
# (--locale=C) and UTF-8, as the store expects.
set -euo pipefail
cmd=${1:-}
dir=${2:-/tmp/magcal-pg-test}
port=${3:-55432}
bin=""
for d in /usr/lib/postgresql/*/bin; do
  [ -x "$d/initdb" ] && bin=$d
done
if [ -z "$bin" ]; then
  bin=$(dirname "$(command -v initdb || echo /nonexistent/initdb)")
fi
[ -x "$bin/initdb" ] || { echo "no initdb found (apt-get install postgresql)" >&2; exit 1; }
as_pg() {
  if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
case "$cmd" in
  start)
    if [ ! -f "$dir/PG_VERSION" ]; then
      mkdir -p "$dir"
      [ "$(id -u)" = 0 ] && chown postgres: "$dir"
      as_pg "$bin/initdb" -D "$dir" -U postgres -A trust -E UTF8 --locale=C >"$dir.initdb.log" 2>&1 ||
        { cat "$dir.initdb.log" >&2; exit 1; }
    fi
    # Many parallel test databases: room for their connections; fsync stays on (the
    # tests of durability mean it).
    as_pg "$bin/pg_ctl" -D "$dir" -l "$dir/server.log" -w \
      -o "-p $port -k $dir -c listen_addresses=127.0.0.1 -c max_connections=500 -c shared_buffers=128MB" \
      start >/dev/null
    echo "postgres://postgres@127.0.0.1:$port/postgres"
    ;;
  stop)
    as_pg "$bin/pg_ctl" -D "$dir" -m fast -w stop >/dev/null
    rm -rf "$dir" "$dir.initdb.log"
    ;;
  halt)
    as_pg "$bin/pg_ctl" -D "$dir" -m fast -w stop >/dev/null
    ;;
  *)
    echo "usage: $0 start|stop|halt [DIR] [PORT]" >&2
    exit 2
    ;;
esac
