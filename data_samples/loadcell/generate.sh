#!/usr/bin/env bash
# Regenerates the synthetic load-cell campaign in this folder (45 logs, manifest.toml, truth.csv).
#   data_samples/loadcell/generate.sh [path/to/hopper]
# True parameters: D = 18 mm, d = 2 mm steel beads (rho = 7800 kg/m^3, m = 3.267e-5 kg),
# width law Q/Q0 = 1 + beta1 exp(-W_B/(beta2 d)) with Q0 = 477 grains/s, beta1 = 0.29, beta2 = 1.3,
# W_B/d = 0.5 1 2 3.5 5 7.5 10 15 22.5, five repeats each scattered by 0.8 % (normal), seed 2026.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
hopper="${1:-$here/../../build/apps/hopper}"
"$hopper" synth loadcell --campaign "$here" --force \
  --outlet-mm 18 --grain-diameter-mm 2 --grain-density-kg-m3 7800 \
  --wb-over-d 0.5,1,2,3.5,5,7.5,10,15,22.5 --repeats 5 \
  --q0-grains-s 477 --beta1 0.29 --beta2 1.3 --repeat-scatter 0.008 --seed 2026
