#!/usr/bin/env bash
# Produces a run log pair with the real CLI (armop plan, then armop simulate --out CSV --mcap MCAP)
# and has node read the MCAP back with @mcap/core against the CSV (mcap_read_back.test.mjs).
# Usage: mcap_read_back.sh ARMOP_EXE SOURCE_DIR. A missing node or web/node_modules fails loudly:
# install.sh installs both.
set -euo pipefail
exe=${1:?usage: mcap_read_back.sh ARMOP_EXE SOURCE_DIR}
src=${2:?usage: mcap_read_back.sh ARMOP_EXE SOURCE_DIR}

if ! command -v node >/dev/null 2>&1; then
  echo "mcap_read_back: node is not installed (bash install.sh installs it)" >&2
  exit 1
fi
if [ ! -d "$src/web/node_modules/@mcap/core" ]; then
  echo "mcap_read_back: $src/web/node_modules/@mcap/core is missing (bash install.sh installs it)" >&2
  exit 1
fi

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$exe" plan --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out "$tmp/t.csv"
"$exe" simulate --traj "$tmp/t.csv" --out "$tmp/log.csv" --mcap "$tmp/log.mcap"
test -s "$tmp/log.mcap" || { echo "mcap_read_back: simulate wrote no MCAP" >&2; exit 1; }

ARMOP_MCAP="$tmp/log.mcap" ARMOP_LOG_CSV="$tmp/log.csv" ARMOP_TRAJ_CSV="$tmp/t.csv" \
  node --test "$src/tests/web/mcap_read_back.test.mjs"
