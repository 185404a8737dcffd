#!/usr/bin/env bash
# Demo of the trajectory path: simulation -> rendered video (with motion blur) -> tracking ->
# comparison with the simulation. The sim step's quick run writes a trajectory frame every 50 ms,
# too coarse to track (grains move several diameters between frames), so this step runs 0.4 s of
# the same scene with a frame every 2 ms, renders it back-lit with a 1 ms exposure, tracks the
# clip and prints the detections against the exact truth (RMS error) and the tracked outlet
# crossings next to the true ones and the simulation's own count. Writes $OUT/video/trajectory/.
set -euo pipefail
dir="$OUT/video/trajectory"
mkdir -p "$dir"
sed 's/^trajectory_interval_s = .*/trajectory_interval_s = 0.002/' "$DATA/scenes/quick.toml" >"$dir/quick_2ms.toml"
grep -q '^trajectory_interval_s = 0.002$' "$dir/quick_2ms.toml"
"$HOPPER" --quiet sim "$dir/quick_2ms.toml" --duration-s 0.4 --out "$dir/sim" --force >/dev/null
"$HOPPER" --quiet synth video --trajectory "$dir/sim/trajectory.h5" --mm-per-px 0.1667 --look backlit \
  --line-y-m 0.025 --exposure-s 0.001 --out "$dir/clip" --force
# The outlet profile from the tracks across the quick scene's outlet (D = 10 mm centred in W = 30 mm:
# x = 10..20 mm = 60..120 px at 0.1667 mm/px), not across the whole counting line.
printf '\n[profile]\nx0_px = %s\nx1_px = %s\n' "$(echo '10 / 0.1667' | bc -l)" "$(echo '20 / 0.1667' | bc -l)" >>"$dir/clip/track.toml"
"$HOPPER" --quiet track "$dir/clip/clip.mkv" --config "$dir/clip/track.toml" --out "$dir/tracks.h5" --force >/dev/null
"$HOPPER" synth compare --truth "$dir/clip/truth.h5" --tracks "$dir/tracks.h5"
jq -r '"simulation          \(.net_crossings) net outlet crossings in \(.simulated_s * 1000 | round) ms (status \(.status))"' \
  "$dir/sim/results.json"
