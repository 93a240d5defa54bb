#!/usr/bin/env bash
# Peak memory must not grow with the number of frames: run `chromadvs simulate` on a short and on a
# 10x longer input and compare the peak resident set size (RSS) of the two runs.
#
#   1. a folder of 8-bit RGB PNG frames (written by the `make_frames` example): the first SHORT
#      frames versus all LONG frames of the same moving scene;
#   2. the built-in stimulus:checker (no disk): --duration STIM_SHORT versus --duration STIM_LONG.
#
# Both go to the counting sink (`--format null`). Exits 1 if any long run's peak RSS is more than
# 20 % above its short run's (or a run fails).
#
# Usage: scripts/memory_long_run.sh            (about 1-2 minutes on a 2-core machine)
# Knobs (environment): SHORT=100 LONG=1000 SIZE=640x480 STIM_SIZE=640x480 STIM_FPS=100
#                      STIM_SHORT=1 STIM_LONG=10 MAX_GROWTH_PCT=20 KEEP=1 (keep the frame folder)
#                      GNU_TIME=none (use the python3 fallback instead of /usr/bin/time)
#                      CARGO_TARGET_DIR (where cargo builds; default target/)
set -euo pipefail

cd "$(dirname "$0")/.."
SHORT=${SHORT:-100}
LONG=${LONG:-1000}
SIZE=${SIZE:-640x480}
STIM_SIZE=${STIM_SIZE:-640x480}
STIM_FPS=${STIM_FPS:-100}
STIM_SHORT=${STIM_SHORT:-1}
STIM_LONG=${STIM_LONG:-10}
MAX_GROWTH_PCT=${MAX_GROWTH_PCT:-20}
TARGET=${CARGO_TARGET_DIR:-target}
GNU_TIME=${GNU_TIME:-/usr/bin/time}

echo "== building (release)" >&2
cargo build --release --quiet -p chromadvs-cli
cargo build --release --quiet -p chromadvs --example make_frames
BIN="$TARGET/release/chromadvs"
MAKE_FRAMES="$TARGET/release/examples/make_frames"

WORK=$(mktemp -d "${TMPDIR:-/tmp}/chromadvs-memory.XXXXXX")
cleanup() { if [ -z "${KEEP:-}" ]; then rm -rf "$WORK"; else echo "kept $WORK" >&2; fi; }
trap cleanup EXIT

# measure NAME CMD...: runs CMD, records its peak RSS (kB) and wall time (s) in $WORK/NAME.{rss,wall}
# and its summary JSON in $WORK/NAME.json. Uses GNU time when present, else python3's
# resource.getrusage(RUSAGE_CHILDREN) (ru_maxrss is in kB on Linux; it also counts the forked
# python's own pages before exec, so it has a floor of about 14 MB and is less sensitive).
measure() {
    local name=$1
    shift
    local json="$WORK/$name.json"
    if [ -x "$GNU_TIME" ]; then
        "$GNU_TIME" -v -o "$WORK/$name.time" "$@" --summary-json "$json"
        sed -n 's/.*Maximum resident set size (kbytes): *//p' "$WORK/$name.time" >"$WORK/$name.rss"
    else
        python3 - "$WORK/$name.rss" "$@" --summary-json "$json" <<'PY'
import resource, subprocess, sys
rc = subprocess.call(sys.argv[2:])
open(sys.argv[1], "w").write(f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}\n")
sys.exit(rc)
PY
    fi
    # Wall time and frames from the run's own summary.
    sed -n 's/^ *"wall_s": *\([0-9.eE+-]*\).*/\1/p' "$json" | tail -1 >"$WORK/$name.wall"
    sed -n 's/^ *"frames": *\([0-9]*\).*/\1/p' "$json" | tail -1 >"$WORK/$name.frames"
}

echo "== writing $LONG PNG frames of $SIZE" >&2
"$MAKE_FRAMES" "$WORK/long" "$LONG" "$SIZE"
mkdir "$WORK/short"
# The short folder is the first SHORT frames of the long one (hard links: no extra disk).
for f in $(ls "$WORK/long" | sort | head -n "$SHORT"); do
    ln "$WORK/long/$f" "$WORK/short/$f" 2>/dev/null || cp "$WORK/long/$f" "$WORK/short/$f"
done

COMMON=(--format null -o /dev/null --quiet)
echo "== folder: $SHORT frames" >&2
measure png_short "$BIN" simulate "$WORK/short" --fps 240 "${COMMON[@]}"
echo "== folder: $LONG frames" >&2
measure png_long "$BIN" simulate "$WORK/long" --fps 240 "${COMMON[@]}"
echo "== stimulus:checker $STIM_SIZE at $STIM_FPS fps: ${STIM_SHORT} s" >&2
measure stim_short "$BIN" simulate stimulus:checker --size "$STIM_SIZE" --fps "$STIM_FPS" --duration "$STIM_SHORT" "${COMMON[@]}"
echo "== stimulus:checker $STIM_SIZE at $STIM_FPS fps: ${STIM_LONG} s" >&2
measure stim_long "$BIN" simulate stimulus:checker --size "$STIM_SIZE" --fps "$STIM_FPS" --duration "$STIM_LONG" "${COMMON[@]}"

fail=0
echo
printf '%-44s %8s %10s %14s %10s\n' "input" "frames" "wall s" "peak RSS kB" "growth"
for pair in "png:folder of $SIZE PNG frames" "stim:stimulus:checker $STIM_SIZE"; do
    key=${pair%%:*}
    label=${pair#*:}
    s_rss=$(cat "$WORK/${key}_short.rss")
    l_rss=$(cat "$WORK/${key}_long.rss")
    growth=$(awk -v s="$s_rss" -v l="$l_rss" 'BEGIN { printf "%+.1f%%", 100 * (l - s) / s }')
    printf '%-44s %8s %10.3f %14s %10s\n' "$label (short)" "$(cat "$WORK/${key}_short.frames")" "$(cat "$WORK/${key}_short.wall")" "$s_rss" ""
    printf '%-44s %8s %10.3f %14s %10s\n' "$label (long)" "$(cat "$WORK/${key}_long.frames")" "$(cat "$WORK/${key}_long.wall")" "$l_rss" "$growth"
    if ! awk -v s="$s_rss" -v l="$l_rss" -v m="$MAX_GROWTH_PCT" 'BEGIN { exit !(l <= s * (1 + m / 100)) }'; then
        echo "FAIL: $label: the long run's peak RSS ($l_rss kB) is more than $MAX_GROWTH_PCT % above the short run's ($s_rss kB)"
        fail=1
    fi
done
if [ "$fail" = 0 ]; then
    echo "OK: peak memory does not grow with the number of frames (long run within $MAX_GROWTH_PCT % of the short run)"
fi
exit "$fail"
