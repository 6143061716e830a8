#!/usr/bin/env bash
# Installs every Debian package Poise needs, then the web view's npm packages (three.js,
# urdf-loader, playwright-core; pinned by deploy/view/package-lock.json) into deploy/view/node_modules.
# Idempotent: installs only what is missing. Uses sudo when not root. POISE_SETUP_WEB=0 leaves out
# the web view's test tools (Chromium, Node.js and the npm packages), as the service image does.
set -euo pipefail
PKGS=(build-essential cmake pkg-config git iproute2
      libeigen3-dev cyclonedds-dev cyclonedds-tools libtorch-dev
      libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
      libgtest-dev libgmock-dev libbenchmark-dev liburdfdom-dev libtinyxml-dev libopenblas0-openmp
      libyaml-cpp-dev nlohmann-json3-dev python3 python3-matplotlib python3-grpcio python3-grpc-tools liborocos-kdl-dev openssl
      docker-compose libcpp-httplib-dev)
web=${POISE_SETUP_WEB:-1}
if [ "$web" != 0 ]; then
  PKGS+=(chromium)
  # Node.js and npm for the web view's packages: Debian's, unless a Node.js is already installed.
  command -v npm > /dev/null || PKGS+=(nodejs npm)
fi
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PKGS[@]} packages present"
else
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# npm ci only when the installed tree is not the locked one (a copy of the lock marks it installed).
view="$(dirname "$0")/../deploy/view"
if [ "$web" = 0 ]; then
  echo "setup: web view packages left out (POISE_SETUP_WEB=0)"
elif cmp -s "$view/package-lock.json" "$view/node_modules/.poise-installed-lock.json"; then
  echo "setup: web view packages present"
else
  echo "setup: installing the web view's npm packages (deploy/view/package-lock.json)"
  (cd "$view" && npm ci --no-audit --no-fund --loglevel=error && cp package-lock.json node_modules/.poise-installed-lock.json)
fi
