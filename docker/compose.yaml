# magcal with a persistent volume for its SQLite file.
#   docker compose -f docker/compose.yaml up -d --build
#   docker compose -f docker/compose.yaml logs magcal | grep "first API token"   # the admin token, printed once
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

volumes:
  magcal-data: {}
