#!/usr/bin/env bash
# Demo step: load-cell campaign -> flow rates. Processes the synthetic sample campaign
# data_samples/loadcell/ (45 logs, D = 18 mm, nine baffle lengths, five repeats) in one call and
# writes $OUT/loadcell/campaign.csv, campaign.h5 and files/<name>.json; then one synthetic log
# with a pause, analysed on its own.
set -euo pipefail
mkdir -p "$OUT/loadcell"
"$HOPPER" --quiet rate --manifest "$DATA/loadcell/manifest.toml" --out "$OUT/loadcell" --force > "$OUT/loadcell/summary.txt"
tail -n 9 "$OUT/loadcell/summary.txt"
"$HOPPER" --quiet synth loadcell --out "$OUT/loadcell/synthetic_pause.csv" --q-grains-s 477 --pauses 1 --seed 7 --force
"$HOPPER" --quiet rate "$OUT/loadcell/synthetic_pause.csv" --outlet-mm 18 --baffle-mm 45 --out "$OUT/loadcell/single" --force
