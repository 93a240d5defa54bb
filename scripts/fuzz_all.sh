#!/usr/bin/env bash
# Fuzzes every event-file decoder in turn with the stable-Rust mutation fuzzer
# (crates/chromadvs/examples/fuzz_decoders.rs), seeded with a small simulated file in each format
# plus the real recordings of ../shared/data/real.
#
# Usage: scripts/fuzz_all.sh [SECONDS_PER_FORMAT]   (default 20)
# Exits non-zero on the first decoder that panics, returns an event off the sensor, or makes an
# allocation above the fuzzer's bound; crashing inputs are kept in fuzz-crashes/.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-20}
cargo build --release -q -p chromadvs-cli --bin chromadvs
cargo build --release -q -p chromadvs --example fuzz_decoders
exe=target/release/chromadvs
fuzz=target/release/examples/fuzz_decoders
seeds=$(mktemp -d)
trap 'rm -rf "$seeds"' EXIT
real=../shared/data/real

# format, seed file name
while read -r fmt file; do
    aps=()
    # The formats that hold APS frames (sensor_msgs/Image in bags and MCAP), so the frame decoders are fuzzed too.
    case $fmt in aedat4 | bag | mcap) aps=(--aps-fps 100) ;; esac
    extra=()
    if [ "$fmt" = db3 ]; then
        # rosbag2 SQLite is read, not written: the real file is the seed.
        file=$real/ros/libcaer_rollover/libcaer_rollover_0.db3
        [ -e "$file" ] || { echo "== $fmt: skipped, $file is missing"; continue; }
    else
        "$exe" simulate stimulus:checker --size 24x16 --duration 0.05 --seed 3 "${aps[@]}" \
            -o "$seeds/$file" --format "$fmt" -q
        file=$seeds/$file
    fi
    case $fmt in
        evt3) [ -e "$real/gen41_evt3.raw" ] && extra+=("$real/gen41_evt3.raw") ;;
        evt2) [ -e "$real/gen3_evt2.raw" ] && extra+=("$real/gen3_evt2.raw") ;;
        dat) [ -e "$real/ncars_sample.dat" ] && extra+=("$real/ncars_sample.dat") ;;
        aedat4) [ -e "$real/dvxplorer_sample.aedat4" ] && extra+=("$real/dvxplorer_sample.aedat4") ;;
        bag) [ -e "$real/ros/evt3_640x480.bag" ] && extra+=("$real/ros/evt3_640x480.bag") ;;
        mcap)
            m=$real/ros/libcaer_cmp_davis346/test_events_2_0.mcap
            [ -e "$m" ] && extra+=("$m")
            ;;
    esac
    echo "== $fmt ($secs s)"
    "$fuzz" --format "$fmt" --sensor-size 1280x720 --seconds "$secs" "$file" "${extra[@]}"
done <<'LIST'
txt seed.txt
csv seed.csv
aedat2 seed2.aedat
aedat3 seed3.aedat
aedat4 seed.aedat4
evt2 seed2.raw
evt3 seed3.raw
dat seed.dat
h5 seed.h5
h5-v2e seed-v2e.h5
h5-dsec seed-dsec.h5
npy seed.npy
npz seed.npz
bag seed.bag
mcap seed.mcap
mcap-dvs seed-dvs.mcap
db3 -
LIST
