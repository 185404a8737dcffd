#!/usr/bin/env bash
# Demo step of fit/: the width law Q = Q0 (1 + beta1 exp(-W_B/(beta2 d))) fitted to the lab
# sample campaign (data_samples/loadcell through `hopper rate`), with Q0 fitted and with Q0 fixed
# to the mean of the wide hoppers (W_B >= 20 mm), weights from the pooled repeat scatter; then
# the same with the per-row standard errors as measured. Checks that the 95 % intervals cover
# the values the sample was generated from (Q0 = 477 grains/s, beta1 = 0.29, beta2 = 1.3).
set -euo pipefail
mkdir -p "$OUT/fit"
if [ ! -f "$OUT/loadcell/campaign.csv" ]; then
  "$HOPPER" --quiet rate --manifest "$DATA/loadcell/manifest.toml" --out "$OUT/loadcell" --force > /dev/null
fi
"$HOPPER" --quiet fit width --data "$OUT/loadcell/campaign.csv" --sigma-model pooled \
  --out "$OUT/fit/width.json" --force --cross-check | tee "$OUT/fit/width.txt" | sed -n '1,13p'
"$HOPPER" --quiet fit width --data "$OUT/loadcell/campaign.csv" --sigma-model pooled --q0 wide-mean \
  --out "$OUT/fit/width_wide_mean.json" --force > "$OUT/fit/width_wide_mean.txt"
"$HOPPER" --quiet fit width --data "$OUT/loadcell/campaign.csv" \
  --out "$OUT/fit/width_measured_se.json" --force > "$OUT/fit/width_measured_se.txt"

status=0
for f in width width_wide_mean width_measured_se; do
  for truth in Q0=477 beta1=0.29 beta2=1.3; do
    name=${truth%=*} value=${truth#*=}
    line=$(jq -r --arg n "$name" --argjson v "$value" \
      '.parameters[] | select(.name == $n) |
       "\(.name) = \(.value) +- \(.sigma) (95 % \(.ci95_low)..\(.ci95_high)); truth \($v): " +
       (if (.ci95_low <= $v and $v <= .ci95_high) then "covered" else "NOT covered" end)' "$OUT/fit/$f.json")
    echo "$f: $line"
    if [ "$f" != width_measured_se ] && [[ "$line" == *"NOT covered"* ]]; then status=1; fi
  done
done
exit $status
