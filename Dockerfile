# adit-server in a container (debian:bookworm). The build runs exactly what CI and the README's
# quick start run: scripts/install-deps.sh (Debian packages only), then ./quickstart build
# (CMake + Ninja, Release). The server runs as the unprivileged user `adit`.
#
#   docker build -t adit .
#   docker run -d -p 50051:50051 -v adit-data:/data adit
#
# The data volume /data holds the SQLite store (adit.sqlite3, WAL) and the tokens file
# /data/tokens (`TOKEN ROLE [ROBOT]` per line, ROLE robot|operator|admin; see the README). The
# server refuses to start without it; put it there before the first start (for example
# `docker run --rm -v adit-data:/data -i adit sh -c 'cat > /data/tokens' < tokens`).
# Other flags: `docker run ... adit /opt/adit/build/bin/adit-server --help`.
FROM debian:bookworm

ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /opt/adit
COPY . .
RUN scripts/install-deps.sh \
 && ./quickstart build \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --system --uid 10001 --user-group --home-dir /data --no-create-home adit \
 && mkdir -p /data \
 && chown adit:adit /data
VOLUME ["/data"]
EXPOSE 50051
USER adit

# grpc.health.v1 probe of the running server (exit 0 = SERVING). With --tls-cert/--tls-key add
# `--health-tls-ca CERT --health-tls-name NAME`.
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
  CMD ["/opt/adit/build/bin/adit-server", "--health-check", "127.0.0.1:50051"]

CMD ["/opt/adit/build/bin/adit-server", "--data", "/data", "--listen", "0.0.0.0:50051", \
     "--tokens", "/data/tokens"]
