#!/usr/bin/env bash
# Demo step of the simulation: the quick hopper scene (a small, low pile; well under a minute)
# with its H5MD trajectory, then the clogging scene (D = 3 d), which reports status "clogged".
set -euo pipefail
mkdir -p "$OUT/sim"
"$HOPPER" --quiet sim "$DATA/scenes/quick.toml" --out "$OUT/sim/quick" --force
"$HOPPER" --quiet sim "$DATA/scenes/clog.toml" --out "$OUT/sim/clog" --force
