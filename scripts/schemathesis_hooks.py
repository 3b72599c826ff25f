"""Schemathesis hooks of scripts/schemathesis.sh: a serializer for NDJSON telemetry bodies
(the schema describes them as a string of lines)."""

import schemathesis


@schemathesis.serializer("application/x-ndjson")
def ndjson(ctx, value):
    if isinstance(value, bytes):
        return value
    return str(value).encode("utf-8")
