# magcal with a persistent volume for its SQLite file (the default profile):
#   docker compose -f docker/compose.yaml up -d --build
#   docker compose -f docker/compose.yaml logs magcal | grep "first API token"   # the admin token, printed once
#
# Or one PostgreSQL and two magcal instances on it (profile `postgres`; put a load balancer in
# front of ports 8081 and 8082, checking GET /healthz):
# (naming the services leaves the SQLite one out):
#   docker compose -f docker/compose.yaml --profile postgres up -d --build postgres magcal-a magcal-b
#   docker compose -f docker/compose.yaml logs magcal-a magcal-b | grep "first API token"
services:
  magcal:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: magcal:latest
    ports:
      - "8080:8080"
    volumes:
      - magcal-data:/data
    environment:
      RUST_LOG: info
      MAGCAL_LOG_FORMAT: json
      # MAGCAL_WORKERS: "2"
      # MAGCAL_MAX_BODY_MB: "512"
      # MAGCAL_EOP_FILE: /data/finals2000A.all
    restart: unless-stopped
    # Time for in-flight requests to finish and running jobs to reach a stage boundary.
    stop_grace_period: 45s

  postgres:
    profiles: ["postgres"]
    image: postgres:16
    environment:
      POSTGRES_USER: magcal
      POSTGRES_PASSWORD: magcal
      POSTGRES_DB: magcal
      POSTGRES_INITDB_ARGS: "--encoding=UTF8 --locale=C"
    volumes:
      - magcal-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U magcal -d magcal"]
      interval: 2s
      timeout: 2s
      retries: 30
    restart: unless-stopped

  magcal-a: &instance
    profiles: ["postgres"]
    image: magcal:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    depends_on:
      postgres:
        condition: service_healthy
    ports:
      - "8081:8080"
    environment:
      RUST_LOG: info
      MAGCAL_LOG_FORMAT: json
      MAGCAL_DATABASE: postgres://magcal:magcal@postgres:5432/magcal
    restart: unless-stopped
    stop_grace_period: 45s

  magcal-b:
    <<: *instance
    ports:
      - "8082:8080"

volumes:
  magcal-data: {}
  magcal-pg: {}
