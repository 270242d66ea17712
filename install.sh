#!/usr/bin/env bash
# Installs every Debian 12 package armop needs to build, test and run, then the browser UI's npm
# packages (web/package-lock.json). Quick when everything is already there: it only calls apt
# when a package is missing and npm only when web/node_modules is out of date.
set -euo pipefail

packages=(
  build-essential cmake pkg-config git curl
  libeigen3-dev libopencv-dev libompl-dev libfcl-dev libassimp-dev
  libsocketcan-dev libcpp-httplib-dev nlohmann-json3-dev libyaml-cpp-dev
  libspdlog-dev libcli11-dev libsqlite3-dev libtinyxml2-dev
  libboost-serialization-dev libboost-filesystem-dev libboost-system-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libaravis-dev libusb-1.0-0-dev aravis-tools
  wrk jq
  chromium
)
# Node: a fresh Debian 12 has none (Debian's nodejs 18 + npm); a machine with its own Node (and
# npm) keeps it, because Debian's npm package conflicts with it.
if ! command -v npm >/dev/null 2>&1; then packages+=(nodejs npm); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -q
  "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# The UI's front-end packages, exactly as locked (they run on Node 18 and later).
web=$(cd "$(dirname "$0")" && pwd)/web
if [ ! -f "$web/node_modules/.package-lock.json" ] ||
   [ "$web/package-lock.json" -nt "$web/node_modules/.package-lock.json" ]; then
  (cd "$web" && npm ci --no-audit --no-fund)
fi
