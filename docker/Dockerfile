# magcal: multi-stage build of the service image.
#   docker build -f docker/Dockerfile -t magcal .      (from the repository root)
# The build stage compiles the release binary (bundled SQLite, zstd and lz4 are C builds, so
# the full Rust image with gcc is used); the runtime stage is a slim Debian with the binary,
# a non-root user and the /data volume for the SQLite file.

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin magcal \
    && cp target/release/magcal /usr/local/bin/magcal

FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --user-group --home-dir /data --shell /usr/sbin/nologin magcal \
    && mkdir -p /data \
    && chown magcal:magcal /data
COPY --from=build /usr/local/bin/magcal /usr/local/bin/magcal
USER magcal:magcal
WORKDIR /data
VOLUME ["/data"]
ENV MAGCAL_LISTEN=0.0.0.0:8080 \
    MAGCAL_DATABASE=/data/magcal.db \
    RUST_LOG=info
EXPOSE 8080
# /healthz is public and checks the database.
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz > /dev/null || exit 1
# SIGTERM (docker stop) shuts the service down cleanly: running jobs are released to the queue.
STOPSIGNAL SIGTERM
ENTRYPOINT ["magcal"]
CMD ["serve"]
