#!/usr/bin/env bash
# Installs every Debian bookworm package Regolith needs to build, test and run.
# Idempotent: installs only what is missing. Works as root, through sudo otherwise.
#   scripts/setup.sh                 build, test and run
#   scripts/setup.sh --python-bench  also python3-torch and python3-skimage, for bench/python
#                                    (the PyTorch peer and the route reference; not needed by CI)
#   scripts/setup.sh --dev           also universal-ctags, for scripts/size_report.py
# Then the ground station's npm packages (web/package-lock.json: OpenLayers, uPlot, esbuild,
# playwright-core, which drives Debian's chromium; it never downloads a browser).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config ccache
  libtorch-dev libopenblas0-pthread
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libompl-dev libboost-serialization-dev libboost-filesystem-dev libboost-system-dev
  liboctomap-dev
  libgdal-dev gdal-bin libproj-dev proj-data libsqlite3-dev sqlite3
  libeigen3-dev libyaml-cpp-dev libcli11-dev libspdlog-dev libabsl-dev nlohmann-json3-dev libcsv-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  openssl libssl-dev
  libcpp-httplib-dev chromium libfreetype-dev fonts-dejavu-core
  libopenmpi-dev openmpi-bin
  python3 python3-grpcio python3-protobuf util-linux
)
# Node.js and npm: the machine's own when it has them (they may not come from Debian).
if ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi
if [ "${1:-}" = "--python-bench" ]; then
  PACKAGES+=(python3-torch python3-skimage python3-gdal)
fi
if [ "${1:-}" = "--dev" ]; then
  PACKAGES+=(universal-ctags)  # scripts/size_report.py
fi
if [ "${1:-}" = "--fuzz" ]; then
  PACKAGES+=(clang libclang-rt-14-dev)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

# npm ci only when the lock file changed since the last install.
web_packages() {
  local web
  web="$(cd "$(dirname "$0")/.." && pwd)/web"
  if [ ! -f "$web/node_modules/.package-lock.json" ] ||
     [ "$web/package-lock.json" -nt "$web/node_modules/.package-lock.json" ]; then
    echo "setup: installing the ground station's npm packages (web/)"
    (cd "$web" && npm ci --no-audit --no-fund --loglevel=error)
  fi
}

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  web_packages
  exit 0
fi

echo "setup: installing ${#missing[@]} missing packages: ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  SUDO=(sudo -n)
else
  echo "setup: need root or password-less sudo to run apt-get for: ${missing[*]}" >&2
  echo "setup: run 'sudo apt-get install ${missing[*]}' yourself, then retry." >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
web_packages
echo "setup: done"
