# cadp-server container: multi-stage from debian:bookworm-slim.
#   docker build -f docker/Dockerfile -t cadp-server .
#   docker run --rm -p 127.0.0.1:50051:50051 -v cadp-data:/var/lib/cadp \
#     -v "$PWD/var/cadp_tokens:/run/secrets/cadp_tokens:ro" cadp-server
# The build stage installs the `build` group of scripts/packages.txt through scripts/setup (the
# same steps CI runs) and builds portable binaries (CADP_NATIVE_ARCH=OFF); the runtime stage
# carries only the `runtime` group and the binaries. The package layers come before the sources,
# so a source change rebuilds only the compile step. The build context is filtered by
# .dockerignore (an allowlist). scripts/container-test builds and runs this image with podman.

FROM debian:bookworm-slim AS build
WORKDIR /src
COPY scripts/setup scripts/packages.txt scripts/
RUN scripts/setup --packages build
# The source folders CMakeLists.txt adds (tests/ and bench/ only with options that are OFF here).
COPY CMakeLists.txt ./
COPY protos protos
COPY core core
COPY server server
COPY clients clients
COPY examples examples
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCADP_NATIVE_ARCH=OFF \
      -DCADP_BUILD_TESTS=OFF -DCADP_BUILD_BENCHMARKS=OFF \
 && cmake --build build --target cadp-server cadpctl \
 && strip build/bin/cadp-server build/bin/cadpctl

FROM debian:bookworm-slim AS runtime
COPY scripts/setup scripts/packages.txt /opt/cadp/scripts/
RUN /opt/cadp/scripts/setup --packages runtime \
 && apt-get clean && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --home-dir /var/lib/cadp --create-home \
      --shell /usr/sbin/nologin cadp
COPY --from=build /src/build/bin/cadp-server /src/build/bin/cadpctl /usr/local/bin/
COPY docker/entrypoint.sh /usr/local/bin/cadp-entrypoint
USER cadp
WORKDIR /var/lib/cadp
# A new named volume mounted here starts as a copy of this folder, owned by cadp.
VOLUME ["/var/lib/cadp"]
EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["cadpctl", "health", "--address=127.0.0.1:50051", "--timeout_s=2"]
# tini as PID 1 forwards SIGTERM so the server drains and exits 0 (grpc#34518); the shutdown
# grace (5 s) stays under docker stop's 10 s. cadp-entrypoint requires a token file (the server
# listens on 0.0.0.0 here), mounted at /run/secrets/cadp_tokens, and execs cadp-server with it.
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/cadp-entrypoint"]
CMD ["--address=0.0.0.0:50051", "--data_dir=/var/lib/cadp", "--shutdown_grace_s=5"]
