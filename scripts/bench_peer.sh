#!/usr/bin/env bash
# Baseline comparison in the same run: a peer video-to-events simulator and chromadvs on the same
# folder of 8-bit RGB PNG frames, end to end (PNG files on disk -> events, events counted and
# discarded), same thresholds, noise off.
#
# Peer: eventcv (PyPI `eventcv`, Rust core with Python bindings; v2e pixel model: sRGB linearised,
# lin-log brightness, per-crossing interpolation, rayon on every core). It takes frames as an array,
# so its end-to-end time is: decode the PNGs with Pillow on a thread pool (one thread per core) +
# ecv.simulate(...) + count. chromadvs: `chromadvs simulate DIR --fps 240 --sensor mono --format null`
# (process wall time, from the shell), plus the colour pipeline (davis346-color) for reference.
# Each is run REPEAT times and the fastest run is reported. Both read from the page cache.
#
# Model differences that make event counts differ somewhat (they are not the same simulator):
#   - brightness: chromadvs L = ln(I + 1e-3) (I linear, 1 = white); eventcv uses v2e's lin-log
#     (linear below 20/255, log above) and has no log_eps parameter;
#   - luma: chromadvs mono = BT.601 weights applied to the sRGB-decoded primaries; eventcv converts
#     RGB to luma itself.
#   - eventcv's defaults are a noisy camera; here: sigma_thres=0, refractory_us=0, cutoff_hz=0
#     (off), leak 0, shot 0, upsample "off" (one pass per frame interval; with these frames its
#     adaptive default does not subdivide either).
#
# The evlib package (PyPI `evlib`) was also considered: it installs quickly, but its frame-to-event
# simulator in the PyPI build (0.13.x) is a PyTorch module that needs torch and opencv (a multi-GB
# install), so it is not tried here.
#
# Usage: scripts/bench_peer.sh        (a few minutes at most; first run creates .venv-bench/)
# Knobs (environment): FRAMES=48 SIZE=1280x720 REPEAT=3 THETA=0.2 PYTHON=python3 VENV=.venv-bench
#                      CARGO_TARGET_DIR (where cargo builds; default target/) KEEP=1 (keep frames)
set -uo pipefail

cd "$(dirname "$0")/.."
FRAMES=${FRAMES:-48}
SIZE=${SIZE:-1280x720}
REPEAT=${REPEAT:-3}
THETA=${THETA:-0.2}
PYTHON=${PYTHON:-python3}
TARGET=${CARGO_TARGET_DIR:-target}
VENV=${VENV:-.venv-bench}
PEER_PKGS=(eventcv==1.0.8 pillow==13.0.0)
W=${SIZE%x*}
H=${SIZE#*x}

echo "== building (release)" >&2
cargo build --release --quiet -p chromadvs-cli || exit 1
cargo build --release --quiet -p chromadvs --example make_frames || exit 1
BIN="$TARGET/release/chromadvs"

WORK=$(mktemp -d "${TMPDIR:-/tmp}/chromadvs-peer.XXXXXX")
cleanup() { if [ -z "${KEEP:-}" ]; then rm -rf "$WORK"; else echo "kept $WORK" >&2; fi; }
trap cleanup EXIT

echo "== writing $FRAMES PNG frames of $SIZE" >&2
"$TARGET/release/examples/make_frames" "$WORK/frames" "$FRAMES" "$SIZE" || exit 1
PIXELS=$((FRAMES * W * H))

# --- peer ---------------------------------------------------------------------------------------
peer_ok=0
peer_line="eventcv: not run"
if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV" >&2
    "$PYTHON" -m venv "$VENV" || echo "could not create $VENV with $PYTHON" >&2
fi
if [ -x "$VENV/bin/python" ] && ! "$VENV/bin/python" -c "import eventcv, PIL" 2>/dev/null; then
    echo "== pip install ${PEER_PKGS[*]} into $VENV" >&2
    timeout 300 "$VENV/bin/pip" install --quiet --disable-pip-version-check "${PEER_PKGS[@]}" >&2 ||
        echo "pip install of the peer failed or timed out" >&2
fi
if [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "import eventcv, PIL" 2>/dev/null; then
    echo "== peer: eventcv $("$VENV/bin/python" -c 'import eventcv; print(eventcv.__version__)'), $REPEAT runs" >&2
    cat >"$WORK/peer.py" <<'PY'
import concurrent.futures as cf, glob, os, sys, time
import numpy as np
from PIL import Image
import eventcv as ecv

folder, repeat, theta = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
files = sorted(glob.glob(os.path.join(folder, "*.png")))
def load(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))
best = None
for _ in range(repeat):
    t0 = time.perf_counter()
    with cf.ThreadPoolExecutor(os.cpu_count()) as pool:
        frames = np.stack(list(pool.map(load, files)))
    t1 = time.perf_counter()
    ev = ecv.simulate(frames, fps=240.0, pos_thres=theta, neg_thres=theta, sigma_thres=0.0,
                      refractory_us=0, cutoff_hz=0.0, leak_rate_hz=0.0, shot_noise_rate_hz=0.0,
                      seed=0, upsample="off")
    n = len(ev)
    t2 = time.perf_counter()
    del ev, frames
    if best is None or t2 - t0 < best[0]:
        best = (t2 - t0, t1 - t0, t2 - t1, n)
print(f"{best[0]:.6f} {best[1]:.6f} {best[2]:.6f} {best[3]}")
PY
    if out=$(timeout 600 "$VENV/bin/python" "$WORK/peer.py" "$WORK/frames" "$REPEAT" "$THETA"); then
        read -r p_wall p_decode p_sim p_events <<<"$out"
        peer_ok=1
    else
        echo "the peer (eventcv) failed or timed out on the frames" >&2
    fi
else
    echo "PEER NOT AVAILABLE: could not install or import eventcv into $VENV; timing chromadvs only" >&2
fi

# --- chromadvs ----------------------------------------------------------------------------------
# run_chromadvs SENSOR EXTRA...: best process wall time (s) and event count over REPEAT runs.
run_chromadvs() {
    local sensor=$1
    shift
    local best="" events=""
    for _ in $(seq "$REPEAT"); do
        local t0 t1
        t0=$(date +%s.%N)
        "$BIN" simulate "$WORK/frames" --fps 240 --sensor "$sensor" --theta-on "$THETA" --theta-off "$THETA" \
            --format null -o /dev/null --quiet --summary-json "$WORK/c.json" "$@" || return 1
        t1=$(date +%s.%N)
        local dt
        dt=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.6f", b - a }')
        if [ -z "$best" ] || awk -v d="$dt" -v b="$best" 'BEGIN { exit !(d < b) }'; then best=$dt; fi
        events=$(sed -n 's/^ *"events_total": *\([0-9]*\).*/\1/p' "$WORK/c.json" | head -1)
    done
    echo "$best $events"
}
echo "== chromadvs --sensor mono, $REPEAT runs" >&2
out=$(run_chromadvs mono) || { echo "chromadvs failed" >&2; exit 1; }
read -r c_wall c_events <<<"$out"
echo "== chromadvs --sensor davis346-color, $REPEAT runs" >&2
out=$(run_chromadvs davis346-color) || { echo "chromadvs failed" >&2; exit 1; }
read -r cc_wall cc_events <<<"$out"

# --- report -------------------------------------------------------------------------------------
mpx() { awk -v p="$PIXELS" -v t="$1" 'BEGIN { printf "%.1f", p / 1e6 / t }'; }
epp() { awk -v e="$1" -v p="$PIXELS" 'BEGIN { printf "%.4f", e / p }'; }
echo
echo "$FRAMES PNG frames of $SIZE ($((PIXELS / 1000000)) Mpixel), 240 fps, theta $THETA, noise off; best of $REPEAT; $(nproc) cores"
printf '%-46s %10s %10s %12s %12s\n' "pipeline (PNG folder -> events, counted)" "wall s" "Mpixel/s" "events" "ev/px/frame"
if [ "$peer_ok" = 1 ]; then
    printf '%-46s %10.3f %10s %12s %12s\n' "eventcv 1.0.8 (Pillow decode + simulate)" "$p_wall" "$(mpx "$p_wall")" "$p_events" "$(epp "$p_events")"
    printf '%-46s %10.3f %10s\n' "  of which PNG decode (Pillow, $(nproc) threads)" "$p_decode" "$(mpx "$p_decode")"
    printf '%-46s %10.3f %10s\n' "  of which ecv.simulate" "$p_sim" "$(mpx "$p_sim")"
else
    echo "eventcv: NOT AVAILABLE (see messages above); no peer baseline in this run"
fi
printf '%-46s %10.3f %10s %12s %12s\n' "chromadvs --sensor mono" "$c_wall" "$(mpx "$c_wall")" "$c_events" "$(epp "$c_events")"
printf '%-46s %10.3f %10s %12s %12s\n' "chromadvs --sensor davis346-color (colour)" "$cc_wall" "$(mpx "$cc_wall")" "$cc_events" "$(epp "$cc_events")"
if [ "$peer_ok" = 1 ]; then
    awk -v a="$p_wall" -v b="$c_wall" -v ea="$p_events" -v eb="$c_events" 'BEGIN {
        printf "chromadvs mono is %.2fx the peer'\''s end-to-end speed; its event count differs by %+.1f%% from the peer'\''s\n", a / b, 100 * (eb - ea) / ea }'
fi
