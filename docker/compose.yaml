# docker compose -f docker/compose.yaml up --build
# Publishes the server on loopback only, keeps runs, metrics and checkpoints in a named volume and
# mounts the token file var/cadp_tokens (make it first: README, Container) as a secret at
# /run/secrets/cadp_tokens, which the image's entrypoint requires.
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
    secrets:
      - cadp_tokens
    stop_grace_period: 10s
    restart: unless-stopped

volumes:
  cadp-data:

secrets:
  cadp_tokens:
    file: ../var/cadp_tokens
