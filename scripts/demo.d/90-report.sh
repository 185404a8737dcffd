#!/usr/bin/env bash
# Demo step of the report: the outputs of the steps before (sim/, loadcell/, fit/, video/ and,
# when those steps exist, the sweep and the calibration) side by side in $OUT/report.html, with
# $OUT/report.json (every number shown) and $OUT/report_files/ (each figure's SVG, data and
# gnuplot script). Parts that are not there are named as missing in both (docs/report.md).
set -euo pipefail
"$HOPPER" --quiet report "$OUT" --out "$OUT/report.html" --force
jq -r '"report: \([.figures[] | select(.status == "made")] | length) of \(.figures | length) figures; parts missing: \([.parts | to_entries[] | select(.value.status != "found") | .key] | join(", ") | if . == "" then "none" else . end)"' \
  "$OUT/report.json"
jq -e '.parts.lab.status == "found" and .parts.sim.status == "found" and ([.figures[] | select(.status == "made")] | length) >= 4' \
  "$OUT/report.json" > /dev/null || { echo "90-report.sh: report without the lab or simulation parts" >&2; exit 1; }
echo "report: $OUT/report.html"
