#!/usr/bin/env bash
# Builds the adit container image with podman from Debian packages only (no image registry is
# needed) and checks it end to end:
#   1. tools: installs podman, debootstrap and what they need with apt-get (only what is missing;
#      not part of scripts/install-deps.sh, the quick start does not need them);
#   2. base:  debian:bookworm minbase by debootstrap from the Debian mirror apt already uses,
#            cached as a tarball in the cache folder (ADIT_IMAGE_CACHE, default
#            /var/cache/adit-image), `podman import`ed as localhost/adit-base:bookworm;
#   3. image: `podman build` of the Dockerfile FROM that base (multi-stage: the runtime image
#            holds no compiler or headers), tag adit:latest (ADIT_IMAGE); the build stage's
#            ccache lives in the cache folder (ADIT_IMAGE_CCACHE, `none` for a cold build), so
#            a rebuild only recompiles what changed;
#   4. run:  a volume for /data with a tokens file, the container started (host network, port
#            ADIT_IMAGE_PORT, default 50151), its HEALTHCHECK run until healthy, a small
#            committed log (data/test/intel_1000.clf.gz) uploaded with the image's own `adit run`,
#            the map, trajectory and robot list read back; then the container is stopped and
#            started again on the same volume, must be healthy again and serve the same submaps
#            and trajectory (within 1e-3 m: the restore optimises again); the map PNG is compared.
# Prints one JSON object (base and image build seconds, image size, checks) and writes it to
# ADIT_IMAGE_JSON when set. Options: --skip-run (stop after step 3), --keep (leave the container
# and volume), --rebuild-base (ignore the cached tarball). Must run as root (debootstrap, apt-get).
# Podman's global flags come from PODMAN_FLAGS (default: runc, which handles hybrid cgroup v1/v2
# hosts where crun refuses to; cgroupfs and events to a file, so neither systemd nor journald is
# needed; add --storage-driver vfs where overlay does not work). Containers get the host's own
# open-file and process limits (podman's defaults exceed them where the kernel's pid_max is
# below the process limit, and without CAP_SYS_RESOURCE the runtime may not raise them).
set -euo pipefail
cd "$(dirname "$0")/.."
skip_run=0 keep=0 rebuild_base=0
for arg in "$@"; do
  case "$arg" in
    --skip-run) skip_run=1 ;;
    --keep) keep=1 ;;
    --rebuild-base) rebuild_base=1 ;;
    -h|--help) sed -n '2,26p' "$0"; exit 0 ;;
    *) echo "build-image: unknown option $arg (see --help)" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "build-image: run as root (debootstrap, apt-get, podman)" >&2; exit 2; }

cache="${ADIT_IMAGE_CACHE:-/var/cache/adit-image}"
image="${ADIT_IMAGE:-adit:latest}"
base="localhost/adit-base:bookworm"
port="${ADIT_IMAGE_PORT:-50151}"
name="adit-image-check"
volume="adit-image-check-data"
read -r -a pflags <<< "${PODMAN_FLAGS:---runtime runc --cgroup-manager cgroupfs --events-backend file}"
pm() { podman "${pflags[@]}" "$@" 2> >(grep -v 'Error validating CNI config' >&2); }
nofile=$(ulimit -Hn)
nproc=$(ulimit -Hu)
pid_max=$(cat /proc/sys/kernel/pid_max)
[ "$nproc" = unlimited ] || [ "$nproc" -gt "$pid_max" ] && nproc=$pid_max
[ "$nofile" = unlimited ] && nofile=1048576
limits=(--ulimit "nofile=$nofile:$nofile" --ulimit "nproc=$nproc:$nproc")
log() { echo "build-image: $*" >&2; }
die() { log "FAILED: $*"; exit 1; }
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN{printf "%.1f", b-a}'; }

# 1. Tools.
tools=(podman debootstrap uidmap runc crun conmon netavark aardvark-dns slirp4netns fuse-overlayfs
       catatonit debian-archive-keyring ca-certificates)
missing=()
for p in "${tools[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
fi

# The Debian mirror apt uses (ADIT_DEBIAN_MIRROR overrides): the first URI of the host's sources
# that ends in /debian, and the matching security archive.
sources() { cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources 2>/dev/null || true; }
mirror="${ADIT_DEBIAN_MIRROR:-$(sources | grep -v '^\s*#' | grep -oE 'https?://[^ ]+/debian/?( |$)' | head -1 | tr -d ' ' || true)}"
mirror="${mirror%/}"
[ -n "$mirror" ] || mirror="http://deb.debian.org/debian"
security="${ADIT_DEBIAN_SECURITY:-$(sources | grep -v '^\s*#' | grep -oE 'https?://[^ ]+/debian-security/?( |$)' | head -1 | tr -d ' ' || true)}"
security="${security%/}"
[ -n "$security" ] || security="http://deb.debian.org/debian-security"

# 2. Base image: debootstrap once, then the cached tarball.
mkdir -p "$cache"
tarball="$cache/debian-bookworm-minbase-amd64.tar.gz"
if [ "$rebuild_base" -eq 1 ] || [ ! -s "$tarball" ]; then
  log "debootstrap --variant=minbase bookworm from $mirror into $tarball"
  t0=$(now)
  rootfs=$(mktemp -d "$cache/rootfs.XXXXXX")
  trap 'rm -rf "$rootfs"' EXIT
  debootstrap --variant=minbase --keyring=/usr/share/keyrings/debian-archive-keyring.gpg \
    bookworm "$rootfs" "$mirror" >"$cache/debootstrap.log" 2>&1 \
    || die "debootstrap (log: $cache/debootstrap.log)"
  cat > "$rootfs/etc/apt/sources.list" <<EOF
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb $security bookworm-security main
EOF
  # What docker's debian images do: no recommends, no caches or lists in the image.
  printf 'APT::Install-Recommends "false";\nAPT::Install-Suggests "false";\n' \
    > "$rootfs/etc/apt/apt.conf.d/90adit-norecommends"
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/* "$rootfs"/tmp/*
  tar --numeric-owner -C "$rootfs" -czf "$tarball.tmp" .
  mv "$tarball.tmp" "$tarball"
  rm -rf "$rootfs"
  trap - EXIT
  base_s=$(elapsed "$t0")
  echo "$base_s" > "$cache/base_build_s"
  log "base tarball built in ${base_s} s"
else
  base_s=$(cat "$cache/base_build_s" 2>/dev/null || echo null)
  log "base tarball from the cache $tarball (built in $base_s s)"
fi
log "podman import $tarball as $base"
pm import --change 'CMD ["/bin/bash"]' --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  "$tarball" "$base" >/dev/null
base_mb=$(pm image inspect --format '{{.Size}}' "$base" | awk '{printf "%.1f", $1/1e6}')

# 3. The image.
log "podman build -t $image (FROM $base)"
t0=$(now)
ccache_dir="${ADIT_IMAGE_CCACHE:-$cache/ccache}"
ccache_volume=()
if [ "$ccache_dir" != none ]; then
  mkdir -p "$ccache_dir"
  ccache_volume=(-v "$ccache_dir:/root/.cache/ccache")
fi
# --format docker: the OCI format has no HEALTHCHECK.
pm build "${limits[@]}" "${ccache_volume[@]}" --format docker --pull=never --network host \
  --build-arg "BASE=$base" -t "$image" -f Dockerfile . >&2 \
  || die "podman build"
build_s=$(elapsed "$t0")
image_mb=$(pm image inspect --format '{{.Size}}' "$image" | awk '{printf "%.1f", $1/1e6}')
# The runtime image must hold no compiler and no headers.
leftovers=$(pm run "${limits[@]}" --rm --network none --entrypoint sh "$image" -c \
  'ls /usr/bin/gcc* /usr/bin/g++* /usr/bin/cc /usr/bin/c++ /usr/bin/clang* /usr/include/c++ /usr/include/grpc* /usr/include/ceres 2>/dev/null; dpkg -l | awk "\$2 ~ /-dev(:|$)/ {print \$2}"' || true)
[ -z "$leftovers" ] || die "the runtime image holds build tools or headers: $leftovers"
log "image $image: ${image_mb} MB (base ${base_mb} MB), built in ${build_s} s"

result() {
  local json
  json=$(printf '{"image": "%s", "base": "%s", "mirror": "%s", "base_tarball_mb": %s, "base_build_s": %s, "image_build_s": %s, "ccache": "%s", "base_mb": %s, "image_mb": %s, "runtime_has_compiler_or_headers": false%s}' \
    "$image" "$base" "$mirror" "$(du -m "$tarball" | cut -f1)" "$base_s" "$build_s" "$ccache_dir" "$base_mb" "$image_mb" "$1")
  echo "$json"
  if [ -n "${ADIT_IMAGE_JSON:-}" ]; then echo "$json" > "$ADIT_IMAGE_JSON"; fi
}
if [ "$skip_run" -eq 1 ]; then result ""; exit 0; fi

# 4. Run, check, restart, check again.
work=$(mktemp -d /tmp/adit_image.XXXXXX)
chmod 0777 "$work"  # the image's CLI runs as its user adit (uid 10001)
cleanup() {
  if [ "$keep" -eq 0 ]; then
    pm rm -f -t 5 "$name" >/dev/null 2>&1 || true
    pm volume rm -f "$volume" >/dev/null 2>&1 || true
    [ -z "${work:-}" ] || rm -rf "$work"
  fi
}
trap cleanup EXIT
work_kept="$work"; work=""; cleanup; work="$work_kept"
robot_token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
operator_token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
printf '%s robot r1\n%s operator\n' "$robot_token" "$operator_token" > "$work/tokens"
pm volume create "$volume" >/dev/null
pm run "${limits[@]}" --rm -i --network none -v "$volume:/data" "$image" sh -c 'cat > /data/tokens' < "$work/tokens"
cli() { pm run "${limits[@]}" --rm --network host -v "$work:/work" -w /work "$image" /opt/adit/bin/adit "$@"; }

# Runs the image's HEALTHCHECK until it passes (podman runs it on a timer only under systemd; here
# it says "unable to get systemd connection to add healthchecks", which is harmless).
wait_healthy() {
  local t0 deadline=$((SECONDS + ${ADIT_IMAGE_HEALTH_TIMEOUT_S:-180}))
  t0=$(now)
  until pm healthcheck run "$name" >/dev/null 2>&1; do
    [ "$(pm inspect --format '{{.State.Running}}' "$name")" = "true" ] \
      || { pm logs "$name" >&2; die "the container exited"; }
    [ $SECONDS -lt $deadline ] || { pm logs "$name" >&2; die "not healthy in time"; }
    sleep 1
  done
  [ "$(pm inspect --format '{{.State.Health.Status}}' "$name")" = "healthy" ] \
    || die "healthcheck passed but the status is $(pm inspect --format '{{.State.Health.Status}}' "$name")"
  elapsed "$t0"
}

log "starting $name on 127.0.0.1:$port with volume $volume"
pm run "${limits[@]}" -d --name "$name" --network host -e "ADIT_PORT=$port" -v "$volume:/data" "$image" >/dev/null
healthy1_s=$(wait_healthy)
log "healthy after ${healthy1_s} s; uploading data/test/intel_1000.clf.gz as robot r1"
cp data/test/intel_1000.clf.gz "$work/"
t0=$(now)
cli run intel_1000.clf.gz --server "127.0.0.1:$port" --token "$robot_token" --robot r1 \
  --no-progress --out /work/run > "$work/run.json" || die "adit run through the container"
upload_s=$(elapsed "$t0")
cli map get --server "127.0.0.1:$port" --token "$operator_token" --out /work/map1.png > "$work/map1.json" \
  || die "adit map get"
[ -s "$work/map1.png" ] || die "empty map"
cli trajectory get --server "127.0.0.1:$port" --token "$operator_token" --robot r1 --out /work/traj1.txt \
  > /dev/null || die "adit trajectory get"
cli robots list --server "127.0.0.1:$port" --token "$operator_token" > "$work/robots1.json" \
  || die "adit robots list"
poses=$(grep -cv '^#' "$work/traj1.txt" || true)
submaps=$(sed -n 's/.*"submaps": *\([0-9]*\).*/\1/p' "$work/robots1.json" | tail -1)
[ "${poses:-0}" -gt 0 ] || die "no trajectory served"
[ "${submaps:-0}" -gt 0 ] || die "no submaps stored"
log "served: $submaps submaps, $poses trajectory poses; restarting on the same volume"

t0=$(now)
pm stop -t 30 "$name" >/dev/null
stop_s=$(elapsed "$t0")
exit_code=$(pm inspect --format '{{.State.ExitCode}}' "$name")
pm start "$name" >/dev/null
healthy2_s=$(wait_healthy)
cli trajectory get --server "127.0.0.1:$port" --token "$operator_token" --robot r1 --out /work/traj2.txt \
  > /dev/null || die "adit trajectory get after the restart"
cli robots list --server "127.0.0.1:$port" --token "$operator_token" > "$work/robots2.json" \
  || die "adit robots list after the restart"
submaps2=$(sed -n 's/.*"submaps": *\([0-9]*\).*/\1/p' "$work/robots2.json" | tail -1)
[ "$submaps2" = "$submaps" ] || die "after the restart $submaps2 submaps, before $submaps"
poses2=$(grep -cv '^#' "$work/traj2.txt" || true)
[ "$poses2" = "$poses" ] || die "after the restart $poses2 trajectory poses, before $poses"
# The restore optimises the graph again: the same trajectory up to rounding.
moved_m=$(paste "$work/traj1.txt" "$work/traj2.txt" | grep -v '^#' | awk '
  $1 != $5 { print "inf"; exit }
  { dx = $2 - $6; dy = $3 - $7; d = sqrt(dx * dx + dy * dy); if (d > m) m = d }
  END { if (NR) printf "%.3g\n", m }' | head -1)
awk -v m="$moved_m" 'BEGIN { exit !(m != "inf" && m + 0 < 1e-3) }' \
  || die "the trajectory moved by $moved_m m across the restart"
cli map get --server "127.0.0.1:$port" --token "$operator_token" --out /work/map2.png > /dev/null \
  || die "adit map get after the restart"
cmp -s "$work/map1.png" "$work/map2.png" && same_map=true || same_map=false
log "after the restart: $submaps2 submaps, $poses2 poses (largest move ${moved_m} m), map identical: $same_map"
result "$(printf ', "healthy_after_start_s": %s, "upload_s": %s, "submaps": %s, "trajectory_poses": %s, "stop_s": %s, "stop_exit_code": %s, "healthy_after_restart_s": %s, "submaps_after_restart": %s, "trajectory_max_move_after_restart_m": %s, "map_png_identical_after_restart": %s' \
  "$healthy1_s" "$upload_s" "$submaps" "$poses" "$stop_s" "$exit_code" "$healthy2_s" "$submaps2" "$moved_m" "$same_map")"
