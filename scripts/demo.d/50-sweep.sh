#!/usr/bin/env bash
# Demo step of sweep/: the W_B sweep of the quick hopper (data_samples/sweeps/quick_width.toml,
# nine widths W_B/d = 0.5 ... 22.5) with one seed instead of two, so it takes well under a
# minute on two cores, then the width law Q = Q0 (1 + beta1 exp(-W_B/(beta2 d))) fitted to its
# campaign.csv. A second run of the same sweep comes from the cache (0 cases run).
set -euo pipefail
mkdir -p "$OUT/sweep"
sed -e 's/^seeds = .*/seeds = [1]/' -e 's/^name = .*/name = "demo_width"/' \
  -e 's#^scene = .*#scene = "'"$DATA"'/scenes/quick.toml"#' \
  "$DATA/sweeps/quick_width.toml" > "$OUT/sweep/demo_width.toml"
"$HOPPER" --quiet sweep "$OUT/sweep/demo_width.toml" --out "$OUT/sweep/demo_width"
"$HOPPER" --quiet sweep "$OUT/sweep/demo_width.toml" --out "$OUT/sweep/demo_width" | head -1
"$HOPPER" --quiet fit width --data "$OUT/sweep/demo_width/campaign.csv" --out "$OUT/sweep/demo_width_fit.json" --force \
  > "$OUT/sweep/demo_width_fit.txt"
jq -r '.parameters[] | "sweep fit: \(.name) = \(.value) +- \(.sigma)"' "$OUT/sweep/demo_width_fit.json"
