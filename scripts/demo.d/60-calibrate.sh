#!/usr/bin/env bash
# Demo step of the calibration: a shortened twin experiment (data_samples/calibration/twin_quick.toml
# with a budget of 25 DEM runs of 0.5 s of flow instead of 50): finds the plate and wall friction
# of the twin hopper from its synthetic lab campaign (made by generate.sh at mu_p = 0.06,
# mu_w = 0.3), prints the summary and checks that the 95 % intervals cover the known values.
# Runs after the sweep step (it drives `hopper sweep`); a few minutes on two cores.
set -euo pipefail
mkdir -p "$OUT/calibrate"
sed -e "s|^campaign = \"twin_lab/|campaign = \"$DATA/calibration/twin_lab/|" \
    -e "s|^base = \"twin_scene.toml\"|base = \"$DATA/calibration/twin_scene.toml\"|" \
    -e "s|^dem_runs = 50 |dem_runs = 25 |" \
    "$DATA/calibration/twin_quick.toml" > "$OUT/calibrate/twin_demo.toml"
"$HOPPER" --quiet calibrate "$OUT/calibrate/twin_demo.toml" --out "$OUT/calibrate/twin" --force \
  | tee "$OUT/calibrate/summary.txt"
jq -e '[.truth[] | .covered_by_ci95] | all' "$OUT/calibrate/twin/calibration.json" > /dev/null \
  || { echo "60-calibrate.sh: a 95 % interval does not cover the twin experiment's truth" >&2; exit 1; }
