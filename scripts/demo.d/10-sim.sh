#!/usr/bin/env bash
# Demo step of the simulation: the quick hopper scene (a small, low pile; well under a minute)
# with its H5MD trajectory and the coarse-grained fields (a [fields] table appended to a copy of
# quick.toml: /fields, the outlet profile, H_Tr and Q from the profile in results.h5/.json), then
# the clogging scene (D = 3 d), which reports status "clogged".
set -euo pipefail
mkdir -p "$OUT/sim"
{ cat "$DATA/scenes/quick.toml"; printf '\n[fields]  # added by scripts/demo.d/10-sim.sh: defaults (docs/scene.md)\n'; } \
  > "$OUT/sim/quick_fields.toml"
"$HOPPER" --quiet sim "$OUT/sim/quick_fields.toml" --out "$OUT/sim/quick" --force
jq -e '.status == "steady" and .fields.snapshots > 0 and (.fields.Q_profile_grains_per_s > 0)' "$OUT/sim/quick/results.json" > /dev/null \
  || { echo "10-sim.sh: quick run without steady Q or fields" >&2; exit 1; }
jq -r '"quick: Q = \(.Q_grains_per_s | floor) ± \(.Q_se_grains_per_s | floor) grains/s counted, \(.fields.Q_profile_grains_per_s | floor) ± \(.fields.Q_profile_se_grains_per_s | floor) from the outlet profile"' \
  "$OUT/sim/quick/results.json"
"$HOPPER" --quiet sim "$DATA/scenes/clog.toml" --out "$OUT/sim/clog" --force
