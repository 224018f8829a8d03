# adit-server in a container, two stages on debian:bookworm (Debian packages only, nothing else
# is downloaded):
#   build:   scripts/install-deps.sh (the packages the README's quick start and CI install), then
#            CMake + Ninja, Release, the two programs only (adit-server, adit); then the list of
#            Debian packages that hold the shared libraries they load (ldd + dpkg -S).
#   runtime: debian:bookworm + exactly those library packages (no compiler, no -dev headers),
#            /opt/adit/bin/{adit-server,adit}, run as the unprivileged user `adit`.
#
#   docker build -t adit .                 (podman: scripts/build-image.sh builds the base from
#   docker run -d -p 50051:50051 -v adit-data:/data adit        Debian packages and runs it all)
#
# BASE names the base image (default debian:bookworm; scripts/build-image.sh passes its local
# debootstrap import). The data volume /data holds the SQLite store (adit.sqlite3, WAL) and the
# tokens file /data/tokens (`TOKEN ROLE [ROBOT]` per line, ROLE robot|operator|admin; see the
# README). The server refuses to start without it; put it there before the first start (for
# example `docker run --rm -v adit-data:/data -i adit sh -c 'cat > /data/tokens' < tokens`).
# ADIT_PORT (default 50051) is the port the server listens on and the health check probes (set it
# with `-e ADIT_PORT=...` when the container shares the host's network). Other flags:
# `docker run ... adit /opt/adit/bin/adit-server --help`; the CLI is /opt/adit/bin/adit.
ARG BASE=debian:bookworm

FROM ${BASE} AS build
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
COPY . .
RUN scripts/install-deps.sh \
 && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
 && cmake --build build -j "$(nproc)" --target adit-server adit \
 && strip build/bin/adit-server build/bin/adit \
 && mkdir -p /out/bin \
 && cp build/bin/adit-server build/bin/adit /out/bin/
# The packages of every shared library the two programs load (a library reached through
# /etc/alternatives, e.g. libblas.so.3, by the file it points to). Bookworm's dpkg records some
# files under /usr/lib and some under /lib, hence the three spellings.
RUN for lib in $(ldd /out/bin/* | awk '$2 == "=>" && $3 ~ /^\// {print $3}' | sort -u); do \
      real=$(readlink -f "$lib"); \
      for path in "$lib" "/usr$lib" "${lib#/usr}" "$real" "/usr$real" "${real#/usr}"; do \
        dpkg -S "$path" 2>/dev/null && continue 2; \
      done; \
      echo "no Debian package holds $lib" >&2; exit 1; \
    done > /out/owners \
 && cut -d: -f1 /out/owners | sort -u > /out/runtime-packages \
 && echo "runtime packages: $(tr '\n' ' ' < /out/runtime-packages)"

FROM ${BASE} AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY --from=build /out/runtime-packages /opt/adit/runtime-packages
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends $(cat /opt/adit/runtime-packages) \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
 && useradd --system --uid 10001 --user-group --home-dir /data --no-create-home adit \
 && mkdir -p /data \
 && chown adit:adit /data
COPY --from=build /out/bin/ /opt/adit/bin/
COPY config/ /opt/adit/config/
ENV ADIT_PORT=50051 PATH=/opt/adit/bin:$PATH
VOLUME ["/data"]
EXPOSE 50051
USER adit
WORKDIR /data

# grpc.health.v1 probe of the running server (exit 0 = SERVING; NOT_SERVING while it restores its
# store). With --tls-cert/--tls-key add `--health-tls-ca CERT --health-tls-name NAME`.
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
  CMD /opt/adit/bin/adit-server --health-check "127.0.0.1:${ADIT_PORT}"

# exec: the server is the container's PID 1 and gets SIGTERM from `docker stop` itself.
CMD exec /opt/adit/bin/adit-server --data /data --listen "0.0.0.0:${ADIT_PORT}" \
    --tokens /data/tokens
