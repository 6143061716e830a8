#!/usr/bin/env bash
# Installs every Debian package Poise needs. Idempotent: installs only what is missing.
# Uses sudo when not root.
set -euo pipefail
PKGS=(build-essential cmake pkg-config git iproute2
      libeigen3-dev cyclonedds-dev cyclonedds-tools libtorch-dev
      libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
      libgtest-dev libgmock-dev libbenchmark-dev liburdfdom-dev libtinyxml-dev libopenblas0-openmp
      libyaml-cpp-dev nlohmann-json3-dev python3 python3-matplotlib python3-grpcio python3-grpc-tools liborocos-kdl-dev openssl
      docker-compose)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PKGS[@]} packages present"
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
