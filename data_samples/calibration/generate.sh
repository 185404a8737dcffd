#!/usr/bin/env bash
# Regenerates the "lab" campaign of the twin experiment twin_quick.toml (data_samples/calibration/):
# DEM runs of the twin hopper (twin_scene.toml: quick.toml with D = 12 mm, a 150 mm box; d = 2 mm) at the known
# friction values of twin_quick.toml's [truth] table, passed through the load-cell synthesiser and
# the load-cell analysis as a lab campaign would be:
#   for each W_B in 4 6 10 14 mm and each of three seeds (101 102 103, other than the calibration's):
#     hopper sim           twin_scene.toml with contact.plate_friction = MU_P, contact.wall_friction = MU_W,
#                          geometry.baffle_length_d = W_B/d, 1 s of flow     -> Q_sim ± σ
#     hopper synth loadcell --q-grains-s Q_sim (one 20 s log with the load cell's noise, drift,
#                          spikes and gaps; its own seed)
#   hopper rate --manifest  -> twin_lab/campaign.csv (per width: the mean of the three repeats,
#                          Q_se from their scatter, which holds the DEM's run-to-run noise)
# Outputs: twin_lab/campaign.csv (+ campaign.h5, files/), twin_lab/dem_runs.csv (every DEM run),
# twin_lab/manifest.toml and the logs, twin_lab/fit_width.json (hopper fit width of the campaign).
# About 12 DEM runs of 2-20 s each.
#   data_samples/calibration/generate.sh [path/to/hopper]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
hopper="${1:-$here/../../build/apps/hopper}"
scene="$here/twin_scene.toml"
MU_P=0.06
MU_W=0.3
out="$here/twin_lab"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$out/logs"
{
  echo "# DEM runs of the twin experiment lab data: twin_scene.toml, plate_friction = $MU_P, wall_friction = $MU_W, 1 s of flow"
  echo "W_B_mm,seed,status,Q_grains_per_s,Q_se_grains_per_s"
} > "$work/dem_runs.csv"
{
  echo "# Twin experiment lab campaign (data_samples/calibration/generate.sh): synthetic load-cell logs"
  echo "# of DEM runs of twin_scene.toml at plate_friction = $MU_P, wall_friction = $MU_W"
  echo "[defaults]"
  echo "outlet_mm = 12"
  echo "grain_diameter_mm = 2"
  echo "grain_density_kg_m3 = 7800"
} > "$out/manifest.toml"
for wb in 4 6 10 14; do
  for seed in 101 102 103; do
    wbd=$(awk -v w="$wb" 'BEGIN { printf "%g", w / 2.0 }')
    sed -e "s/^wall_friction = .*/wall_friction = $MU_W\nplate_friction = $MU_P/" \
        -e "s/^baffle_length_d = .*/baffle_length_d = $wbd/" \
        -e "s/^seed = .*/seed = $seed/" "$scene" > "$work/scene.toml"
    "$hopper" --quiet sim "$work/scene.toml" --out "$work/run" --threads 1 --force
    read -r status q qse < <(jq -r '"\(.status) \(.Q_grains_per_s) \(.Q_se_grains_per_s)"' "$work/run/results.json")
    echo "$wb,$seed,$status,$q,$qse" >> "$work/dem_runs.csv"
    if [ "$status" != steady ] || ! awk -v q="$q" 'BEGIN { exit !(q > 0) }'; then
      echo "generate.sh: W_B = $wb mm, seed $seed: status $status, Q = $q: no flow rate for the lab data" >&2
      exit 3
    fi
    log="D12_WB$(printf '%05.2f' "$wb")mm_s$seed.csv"
    "$hopper" --quiet synth loadcell --out "$out/logs/$log" --q-grains-s "$q" --grain-diameter-mm 2 \
      --grain-density-kg-m3 7800 --seed "$((seed * 100 + ${wb%.*}))" --force
    printf '\n[[run]]\nfile = "logs/%s"\nbaffle_mm = %s\nrepeat = %s\n' "$log" "$wb" "$((seed - 100))" >> "$out/manifest.toml"
  done
done
cp "$work/dem_runs.csv" "$out/dem_runs.csv"
"$hopper" --quiet rate --manifest "$out/manifest.toml" --out "$out" --force > "$out/summary.txt"
cat "$out/summary.txt"
# The width law of the campaign, the lab target of twin_width_fit.toml.
(cd "$here" && "$hopper" --quiet fit width --data twin_lab/campaign.csv --sigma-model pooled --out twin_lab/fit_width.json --force > /dev/null)
