#!/bin/sh
# The container's cadp-server (under tini), with the token file it requires: the server listens
# on 0.0.0.0 inside the container, so without tokens anyone who reaches the published port could
# create, delete and read runs. The file (`<role> <token>` lines; docs/api.md, Security) is a
# mounted secret at /run/secrets/cadp_tokens (compose's `secrets:`, or
# `-v "$PWD/var/cadp_tokens:/run/secrets/cadp_tokens:ro"`), or at the path in CADP_TOKEN_FILE.
# TLS is optional: mount the PEM files too and pass --tls_cert/--tls_key after the image name.
set -eu
tokens="${CADP_TOKEN_FILE:-/run/secrets/cadp_tokens}"
if [ -e "$tokens" ]; then
  exec cadp-server --auth_token_file="$tokens" "$@"
fi
for arg in "$@"; do
  case "$arg" in
    --auth_token_file=* | --tls_client_ca=* | --insecure_listen | --insecure_listen=true)
      exec cadp-server "$@" ;;
  esac
done
echo "cadp-server: refusing to start without a token file (the container listens on 0.0.0.0): mount one at $tokens, or set CADP_TOKEN_FILE (docs/api.md, Security)" >&2
exit 2
