#!/usr/bin/env bash
# Make the README's picture and short video of the default demo with spherofuse's own commands.
# Usage: bash docs/media/make_media.sh   (from the repository root; needs .venv, about a minute)
set -euo pipefail
BIN=${BIN:-.venv/bin}
RUN=${RUN:-$(mktemp -d)/demo}
"$BIN/spherofuse" demo --out "$RUN" --force -q
"$BIN/spherofuse" mesh "$RUN" --force -q   # surfaces as in the paper's figure 7
# three moments of the fusion, side by side (first, middle, last frame)
"$BIN/spherofuse" render "$RUN" --out "$RUN/stills" --force -q --no-video --camera oblique --size 480x270 \
    --frames 0,250,-1
"$BIN/python" - "$RUN/stills/frames" docs/media/demo.png <<'PY'
import sys
from pathlib import Path
from PIL import Image
frames = [Image.open(p) for p in sorted(Path(sys.argv[1]).glob("frame_*.png"))]
strip = Image.new("RGB", (sum(f.width for f in frames), frames[0].height), "white")
x = 0
for f in frames:
    strip.paste(f, (x, 0))
    x += f.width
strip.save(sys.argv[2], optimize=True)
PY
# the whole run as a short video (500 frames at 30 fps: 17 s)
"$BIN/spherofuse" render "$RUN" --out "$RUN/video" --force -q --no-png --camera oblique --size 640x360 --crf 27
cp "$RUN/video/fusion.mp4" docs/media/demo.mp4
ls -l docs/media/demo.png docs/media/demo.mp4
