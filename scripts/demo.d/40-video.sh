#!/usr/bin/env bash
# Video demo: tracks the two shipped synthetic clips (back-lit and front-lit) and renders and
# tracks a fresh clip with motion blur and MJPG compression. Writes $OUT/video/.
set -euo pipefail
mkdir -p "$OUT/video"
for look in backlit frontlit; do
  "$HOPPER" --quiet track "$DATA/video/$look/clip.mkv" --config "$DATA/video/$look/track.toml" \
    --out "$OUT/video/${look}_tracks.h5" --force
done
"$HOPPER" --quiet synth video --out "$OUT/video/mjpg_clip" --codec mjpg --exposure 0.5 --frames 100 \
  --width-px 240 --height-px 160 --seed 3 --force
"$HOPPER" --quiet track "$OUT/video/mjpg_clip/clip.avi" --config "$OUT/video/mjpg_clip/track.toml" \
  --out "$OUT/video/mjpg_tracks.h5" --force
