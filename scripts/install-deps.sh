#!/usr/bin/env bash
# Installs adit's build and run dependencies from Debian 12 packages, only what is missing.
# Used by ./quickstart, the Dockerfile and CI alike. With arguments it installs those packages
# instead, only what is missing (scripts/check-thread-safety.sh: clang-14).
# libpq-dev: the PostgreSQL store (adit-server --store); postgresql: the server its tests start
# (initdb / pg_ctl in a temporary directory, testing/postgres_fixture.h).
set -euo pipefail
packages=(
  build-essential cmake ninja-build ccache pkg-config
  libceres-dev libsuitesparse-dev libeigen3-dev libgoogle-glog-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev
  libsqlite3-dev zlib1g-dev libpng-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev
  libboost-dev libssl-dev libcpp-httplib-dev chromium-headless-shell
  libpq-dev postgresql
)
if [ $# -gt 0 ]; then packages=("$@"); fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "adit: installing ${#missing[@]} missing Debian packages: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
