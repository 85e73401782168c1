# docker compose -f docker/compose.yaml up --build
# Publishes the server on loopback only and keeps runs, metrics and checkpoints in a named volume.
services:
  cadp-server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: cadp-server:latest
    ports:
      - "127.0.0.1:50051:50051"
    volumes:
      - cadp-data:/var/lib/cadp
    stop_grace_period: 10s
    restart: unless-stopped

volumes:
  cadp-data:
