# cadp-server container: multi-stage from debian:bookworm-slim.
#   docker build -f docker/Dockerfile -t cadp-server .
#   docker run --rm -p 127.0.0.1:50051:50051 -v cadp-data:/var/lib/cadp cadp-server
# The build stage installs the `build` group of scripts/packages.txt through scripts/setup (the
# same steps CI runs) and builds portable binaries (CADP_NATIVE_ARCH=OFF); the runtime stage
# carries only the `runtime` group and the binaries.

FROM debian:bookworm-slim AS build
WORKDIR /src
COPY scripts/setup scripts/packages.txt scripts/
RUN scripts/setup --packages build
COPY CMakeLists.txt ./
COPY core core
COPY protos protos
COPY server server
COPY clients clients
COPY bench bench
COPY tests tests
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCADP_NATIVE_ARCH=OFF \
      -DCADP_BUILD_TESTS=OFF -DCADP_BUILD_BENCHMARKS=OFF \
 && cmake --build build --target cadp-server cadpctl

FROM debian:bookworm-slim AS runtime
COPY scripts/setup scripts/packages.txt /opt/cadp/scripts/
RUN /opt/cadp/scripts/setup --packages runtime \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/cadp --create-home cadp
COPY --from=build /src/build/bin/cadp-server /src/build/bin/cadpctl /usr/local/bin/
USER cadp
WORKDIR /var/lib/cadp
VOLUME ["/var/lib/cadp"]
EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["cadpctl", "health", "--address=127.0.0.1:50051", "--timeout_s=2"]
# tini as PID 1 forwards SIGTERM so the server drains and exits 0 (grpc#34518); the shutdown
# grace stays under docker stop's 10 s.
ENTRYPOINT ["/usr/bin/tini", "--", "cadp-server"]
CMD ["--address=0.0.0.0:50051", "--data_dir=/var/lib/cadp", "--shutdown_grace_s=5"]
