#!/usr/bin/env bash
# Demo step of the speed-against-error study (docs/speed-vs-error.md): hopper study speed-error
# on the quick scene, 7 settings (the reference at time.step_s = "auto"; dt = 2 and 3 x the
# reference step; skin 0.1 and 0.5 d; E x 0.5 and x 0.25) x 2 seeds x 1 s of flow: about 70
# CPU-s, some 35 s on two idle cores. At this length every ΔQ/Q has an error of ~7 % ("not
# resolved"): the demo shows the command, the costs and the table hopper report draws
# ($OUT/speed_error/table.md), not a 1 % answer. A second run comes from the cache (0 cases run).
set -euo pipefail
"$HOPPER" --quiet study speed-error "$DATA/scenes/quick.toml" --out "$OUT/speed_error" --repeats 2 --duration-s 1 \
  > "$OUT/speed_error.txt" 2>&1 || { cat "$OUT/speed_error.txt" >&2; exit 1; }
"$HOPPER" --quiet study speed-error "$DATA/scenes/quick.toml" --out "$OUT/speed_error" --repeats 2 --duration-s 1 | tail -1
jq -r '.settings[] | "speed-error: \(.setting): dQ/Q = \(if .dQ_rel_se == null then "reference" else "\(.dQ_rel * 100 | . * 100 | round / 100) +- \(.dQ_rel_se * 100 | . * 100 | round / 100) %" end), cost \(.cost_rel * 100 | round / 100) x reference: \(.verdict)"' \
  "$OUT/speed_error/speed_error.json"
