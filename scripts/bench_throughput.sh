#!/usr/bin/env bash
# End-to-end throughput of `chromadvs simulate` (issue 17): 100 8-bit grey frames of 1280 x 720 of
# a panning dead-leaves scene (crates/chromadvs/examples/make_pan_frames.rs: a procedural model of
# natural-image statistics, about 8.3 M events at theta 0.2), read
#   - as a folder of PNG files (the image crate's default compression),
#   - as a folder of uncompressed TIFF files,
#   - as a video (ffmpeg: FFV1, lossless, grey, in Matroska: `video`),
#   - as a lossless H.264 video (libx264 -qp 0 -preset ultrafast, Matroska: `h264`; x264 here has no
#     grey, so it is stored as full-range 4:2:0 with constant chroma, and read back as RGB),
# and simulated with `--sensor mono --theta-on 0.2 --theta-off 0.2` into `--format null` and into
# real sinks (AEDAT 4 with its default LZ4, EVT 3.0). Each case is run REPEAT times; the fastest
# wall time is reported with its CPU time (user + sys), and Mpixel/s = 100 x 1280 x 720 / wall.
#
# With BASE=/path/to/other/chromadvs (e.g. a build of main) both binaries run on the same files in
# the same rounds, alternating (the order swapped every round), and the event files of the two are
# compared by SHA-256: the script fails if any differ.
#
# Usage: scripts/bench_throughput.sh            (about a minute)
# Knobs (environment): BASE (baseline binary) BIN (binary under test; default: build target/release)
#                      FRAMES=100 SIZE=1280x720 REPEAT=5 FORMATS="null aedat4 evt3" INPUTS="png tiff video h264"
#                      CARGO_TARGET_DIR KEEP=1 (keep the frames) WORK=DIR (reuse a folder of frames)
set -uo pipefail

cd "$(dirname "$0")/.."
FRAMES=${FRAMES:-100}
SIZE=${SIZE:-1280x720}
REPEAT=${REPEAT:-5}
FORMATS=${FORMATS:-null aedat4 evt3}
INPUTS=${INPUTS:-png tiff video h264}
TARGET=${CARGO_TARGET_DIR:-target}
W=${SIZE%x*}
H=${SIZE#*x}
PIXELS=$((FRAMES * W * H))

if [ -z "${BIN:-}" ]; then
    echo "== building (release)" >&2
    cargo build --release --quiet -p chromadvs-cli || exit 1
    BIN="$TARGET/release/chromadvs"
fi
cargo build --release --quiet -p chromadvs --example make_pan_frames || exit 1

if [ -z "${WORK:-}" ]; then
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/chromadvs-throughput.XXXXXX")
    cleanup() { if [ -z "${KEEP:-}" ]; then rm -rf "$WORK"; else echo "kept $WORK" >&2; fi; }
    trap cleanup EXIT
fi
mkdir -p "$WORK/out"
if [ ! -d "$WORK/png" ]; then
    "$TARGET/release/examples/make_pan_frames" "$WORK/png" "$FRAMES" "$SIZE" || exit 1
fi
if [[ " $INPUTS " == *" tiff "* ]] && [ ! -d "$WORK/tiff" ]; then
    "$TARGET/release/examples/make_pan_frames" "$WORK/tiff" "$FRAMES" "$SIZE" --tiff || exit 1
fi
if [[ " $INPUTS " == *" video "* ]] && [ ! -f "$WORK/video.mkv" ]; then
    ffmpeg -nostdin -v error -framerate 240 -i "$WORK/png/frame_%06d.png" -c:v ffv1 -pix_fmt gray \
        "$WORK/video.mkv" || exit 1
fi
if [[ " $INPUTS " == *" h264 "* ]] && [ ! -f "$WORK/h264.mkv" ]; then
    ffmpeg -nostdin -v error -framerate 240 -i "$WORK/png/frame_%06d.png" -c:v libx264 -qp 0 -preset ultrafast \
        "$WORK/h264.mkv" || exit 1
fi
echo "== inputs: $(du -sh "$WORK/png" | cut -f1) PNG, $(du -sh "$WORK/tiff" 2>/dev/null | cut -f1) TIFF," \
    "$(du -sh "$WORK/video.mkv" 2>/dev/null | cut -f1) FFV1, $(du -sh "$WORK/h264.mkv" 2>/dev/null | cut -f1) H.264" >&2

input_path() {
    case $1 in
    png) echo "$WORK/png" ;;
    tiff) echo "$WORK/tiff" ;;
    video) echo "$WORK/video.mkv" ;;
    h264) echo "$WORK/h264.mkv" ;;
    esac
}
ext_of() {
    case $1 in
    null) echo "null" ;;
    aedat4) echo "aedat4" ;;
    evt3) echo "raw" ;;
    esac
}

# run_once NAME BINARY INPUT FORMAT: one run; appends "wall cpu" to $WORK/NAME.INPUT.FORMAT.times.
run_once() {
    local name=$1 bin=$2 input=$3 fmt=$4
    local out="$WORK/out/$name.$input.$(ext_of "$fmt")"
    local fps=()
    case $input in png | tiff) fps=(--fps 240) ;; esac
    [ "$fmt" = null ] && out=/dev/null
    rm -f "$WORK/out/$name.$input.$(ext_of "$fmt")"
    /usr/bin/time -f "%e %U %S" -o "$WORK/time.txt" "$bin" simulate "$(input_path "$input")" "${fps[@]}" \
        --sensor mono --theta-on 0.2 --theta-off 0.2 --format "$fmt" -o "$out" --quiet \
        --summary-json "$WORK/out/$name.$input.$fmt.json" --overwrite || return 1
    awk '{ printf "%.3f %.3f\n", $1, $2 + $3 }' "$WORK/time.txt" >>"$WORK/$name.$input.$fmt.times"
}

NAMES=(new)
declare -A BINS=([new]="$BIN")
if [ -n "${BASE:-}" ]; then
    NAMES=(base new)
    BINS[base]="$BASE"
fi
echo "== load before: $(uptime)" >&2
rm -f "$WORK"/*.times
for round in $(seq "$REPEAT"); do
    order=("${NAMES[@]}")
    if [ $((round % 2)) -eq 0 ] && [ ${#NAMES[@]} -eq 2 ]; then order=(new base); fi
    for input in $INPUTS; do
        for fmt in $FORMATS; do
            for name in "${order[@]}"; do
                run_once "$name" "${BINS[$name]}" "$input" "$fmt" || {
                    echo "FAILED: $name $input $fmt" >&2
                    exit 1
                }
            done
        done
    done
done
echo "== load after: $(uptime)" >&2

status=0
echo
echo "| input | sink | binary | best wall s | CPU s (that run) | Mpixel/s | events | SHA-256 of the file (first 16) |"
echo "|---|---|---|---|---|---|---|---|"
for input in $INPUTS; do
    for fmt in $FORMATS; do
        declare -A SHA=()
        for name in "${NAMES[@]}"; do
            read -r wall cpu < <(sort -n "$WORK/$name.$input.$fmt.times" | head -1)
            events=$(grep -o '"events_total": *[0-9]*' "$WORK/out/$name.$input.$fmt.json" | grep -o '[0-9]*$')
            sha="-"
            if [ "$fmt" != null ]; then
                sha=$(sha256sum "$WORK/out/$name.$input.$(ext_of "$fmt")" | cut -c1-16)
            fi
            SHA[$name]=$sha
            mpx=$(awk -v p="$PIXELS" -v t="$wall" 'BEGIN { printf "%.1f", p / t / 1e6 }')
            echo "| $input | $fmt | $name | $wall | $cpu | $mpx | $events | $sha |"
        done
        if [ ${#NAMES[@]} -eq 2 ] && [ "${SHA[base]}" != "${SHA[new]}" ]; then
            echo "OUTPUT DIFFERS: $input $fmt: base ${SHA[base]} new ${SHA[new]}" >&2
            status=1
        fi
        unset SHA
    done
done
exit $status
