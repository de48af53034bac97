#!/bin/sh
# Records one hhma episode and takes the README's screenshot of it (../mcap-viewer.png).
#
#   docs/recording/screenshot/hhma-episode.sh [OUT.png]
#   HHMA=/path/to/hhma docs/recording/screenshot/hhma-episode.sh [OUT.png]
#
# HHMA: the hhma binary (default: hhma on PATH). It runs from the repository root, where
# it finds configs/ and models/. The recording goes to out/ep.mcap beside this script;
# OUT.png defaults to ../mcap-viewer.png. Needs 'npm ci' here and Chromium (README.md).
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../../.." && pwd)
HHMA=${HHMA:-hhma}
OUT=${1:-$HERE/../mcap-viewer.png}
case $OUT in /*) ;; *) OUT=$PWD/$OUT ;; esac

mkdir -p "$HERE/out"
rm -f "$HERE/out/ep.mcap"
(cd "$ROOT" && "$HHMA" episode --planner rl --seed 1 --record "$HERE/out/ep.mcap")
# The default seek is the recording's last message: tick 32, when f0/uuv3 finds the target
# and /episode (the summary) is written.
cd "$HERE"
node screenshot.mjs out/ep.mcap "$OUT" --size 1120x700 --no-sidebar --time-format sec
