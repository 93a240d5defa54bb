#!/usr/bin/env python3
"""Reconstruction quality table: every method on every scene, sensor and realism; writes QUALITY.md.

Usage: scripts/quality.py [--chromadvs PATH] [--work DIR] [--output QUALITY.md] [--duration S] [--seed N]
Needs only the Python standard library and a built chromadvs (`cargo build --release`).

For each scene (stimulus:rainbow, stimulus:blobs, stimulus:checker) on each sensor (sdavis192 at its
188x192, davis346-color at its 346x260), with ideal and `--realism typical` pixels, the script runs

    chromadvs simulate stimulus:SCENE --sensor S --size WxH --duration D --realism R --seed N \
        --aps-fps 20 --save-frames truth/ -o events.aedat4

and then, for each method (naive, poisson, complementary) and each of three start protocols,

    known start: --init truth/log/000000.npy --white-balance none --ccm sensor
                 (the paper's simulation protocol: the initial frame is known; colour from the
                 sensor model's exact crosstalk inverse, so the only errors are the method's)
    APS start:   --init aps --white-balance none --ccm sensor (complementary also --anchor frames):
                 the DAVIS case, the first 8-bit APS frame of the file (20 frames/s, 10 ms exposure,
                 read noise) starts the integration; the complementary filter is anchored to every frame
    blind start: --init gray (nothing known; the default colour pipeline: the sensor's crosstalk undone,
                 then the paper's grey world and W scaling)

    chromadvs reconstruct events.aedat4 -o recon/ --method M ...
    chromadvs eval --truth truth/ --recon recon/ --json [--checker]

and tabulates PSNR, SSIM (EVREAL's), mean CIEDE2000 and, for the chart, the per-patch CIEDE2000.

Natural video: ../shared/data/video/carphone_pristine.mp4 (176x144, 29.97 frames/s, 120 frames) on
davis346-color, ideal and typical pixels, blind start, every method (and `learned` when the built
chromadvs has it), each without and with the default denoising:

    chromadvs simulate carphone_pristine.mp4 --sensor davis346-color --realism R --seed N \
        --save-frames truth/ -o events.aedat4
    chromadvs reconstruct events.aedat4 -o recon/ --method M --init gray \
        --frame-times truth/timestamps.txt [--denoise default]
    (no --init for learned: it has no initial frame)
    chromadvs eval --truth truth/ --recon recon/ --json --fit-luma

raw and after a per-frame gain/offset fit of luma (`--fit-luma`), with a grid of example frames
(quality/carphone.png). Then the denoising table of scripts/denoise_quality.py.
Everything is seeded, so a rerun gives the same table.
"""

import argparse
import json
import pathlib
import subprocess
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
SCENES = ["rainbow", "blobs", "checker"]
SENSORS = {"sdavis192": "188x192", "davis346-color": "346x260"}
REALISMS = ["ideal", "typical"]
METHODS = ["naive", "poisson", "complementary"]
SENSOR_COLOUR = ["--white-balance", "none", "--ccm", "sensor"]
PROTOCOLS = {
    "known": lambda truth, method: ["--init", str(truth / "log" / "000000.npy"), *SENSOR_COLOUR],
    "aps": lambda truth, method: ["--init", "aps", *SENSOR_COLOUR]
    + (["--anchor", "frames"] if method == "complementary" else []),
    "blind": lambda truth, method: ["--init", "gray"],
}
APS_FPS = 20
ROOT = pathlib.Path(__file__).resolve().parent.parent
VIDEO = ROOT.parent / "shared" / "data" / "video" / "carphone_pristine.mp4"
VIDEO_SENSOR = "davis346-color"
VIDEO_VARIANTS = [("none", []), ("default", ["--denoise", "default"])]
# Frames shown in the example grid (indices into the truth's 120 frames).
GRID_FRAMES = [60]
GRID = "quality/carphone.png"

def run(cmd, what):
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"quality.py: {what} failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr.strip()}")
    return p.stdout, time.perf_counter() - t0


def video_report(L, a, rows):
    """The natural-video section of QUALITY.md."""
    L.append("## Natural video, blind start: carphone\n")
    L.append(f"`../shared/data/video/carphone_pristine.mp4` (176×144, 29.97 frames/s, 120 frames: real colour "
             f"video, never used to tune anything) simulated on {VIDEO_SENSOR} (RGGB), seed {a.seed}, then "
             "reconstructed from events alone: `--init gray` (nothing known), one output frame at each truth "
             "time (`--frame-times truth/timestamps.txt`), the paper's colour pipeline (grey world), without "
             "and with `--denoise default`. Scored by `chromadvs eval --fit-luma` on all 120 frames: SSIM and "
             "PSNR of luma and mean ΔE00 as they are, and SSIM and PSNR again after a per-frame least-squares "
             "gain and offset of the reconstruction's luma (`luma_fit`: events carry only changes, so from a "
             "guessed start the intensity scale is not known). \"left out\" is what the run's summary lists: "
             "events removed by denoising and by the Poisson support test, as a share of the events read.\n")
    L.append("| pixels | method | `--denoise` | SSIM | PSNR dB | ΔE00 | SSIM, fitted | PSNR dB, fitted | mean fitted gain | "
             "events | left out |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        out = sum(r["left_out"].values())
        L.append(f"| {r['realism']} | {r['method']} | {r['denoise']} | {r['ssim']:.3f} | {fmt(r['psnr'], 2)} | "
                 f"{r['de']:.2f} | {r['fit']['ssim']:.3f} | {fmt(r['fit']['psnr'], 2)} | {r['fit']['gain']:.2f} | "
                 f"{r['events']:,} | {100 * out / max(r['events'], 1):.1f} % |")
    L.append("")
    cols = ["truth"] + [f"{r['method']}{' + denoise' if r['denoise'] != 'none' else ''}"
                        for r in grid_columns([r for r in rows if r["realism"] == REALISMS[0]])]
    if any(r["method"] != x["method"] or r["denoise"] != x["denoise"] for r, x in zip(
            grid_columns([r for r in rows if r["realism"] == REALISMS[0]]),
            grid_columns([r for r in rows if r["realism"] == REALISMS[-1]]))):
        cols.append("(the denoised column is each row's best denoised method)")
    L.append(f"Example frames ({GRID}): frame {', '.join(str(k) for k in GRID_FRAMES)} (t = "
             f"{', '.join(f'{k / 29.97:.2f} s' for k in GRID_FRAMES)}); rows: {', '.join(REALISMS)} pixels; "
             f"columns: {', '.join(cols)}.\n")
    L.append(f"![carphone: truth and each method, blind start]({GRID})\n")
    best = {}
    for realism in REALISMS:
        mine = [r for r in rows if r["realism"] == realism]
        b = max(mine, key=lambda r: r["ssim"])
        best[realism] = b
    for realism in REALISMS:
        pairs = [(r, x) for r in rows for x in rows if r["realism"] == x["realism"] == realism
                 and r["method"] == x["method"] and r["denoise"] == "none" and x["denoise"] != "none"]
        if not pairs:
            continue
        share = [sum(v for k, v in x["left_out"].items() if k.startswith("denoise")) / max(x["events"], 1)
                 for _, x in pairs]
        up = [r["method"] for r, x in pairs if x["ssim"] > r["ssim"]]
        de = [r["method"] for r, x in pairs if x["de"] < r["de"]]
        span = f"{100 * min(share):.1f}" + (f"–{100 * max(share):.1f}" if max(share) - min(share) >= 5e-4 else "")
        L.append(f"{realism} pixels: `--denoise default` removes {span} % of "
                 f"the events; it raises raw SSIM for {', '.join(up) or 'no method'} and lowers ΔE00 for "
                 f"{', '.join(de) or 'no method'}.")
    L.append("")
    L.append("Ideal pixels emit no noise, so whatever denoising removes there is signal: a 29.97 frames/s video is "
             "simulated by interpolating each pixel between frames 33 ms apart, so the events of neighbouring "
             "pixels for one change are often further apart than the filter's 5 ms window (the table of the "
             "next section, on a 1000 frames/s stimulus, is the case the defaults were chosen for).\n")
    L.append("Best by raw SSIM: " + "; ".join(
        f"{k}: {b['method']}{' with denoising' if b['denoise'] != 'none' else ''} (SSIM {b['ssim']:.3f}, "
        f"ΔE00 {b['de']:.2f})" for k, b in best.items()) + ".\n")
    learned_against_firenet(L, rows)


# FireNet (38k parameters, 2020) on the same carphone events, colour by CFA sub-images, as issue 13
# measured it with its authors' evaluation code; not rerun here. Target: SSIM ≥ FireNet + 0.05 and
# ΔE00 ≤ 0.85 × FireNet's.
FIRENET = {"typical": (0.47, 19.9), "ideal": (0.54, 21.0)}


def learned_against_firenet(L, rows):
    """The learned method's rows beside FireNet's numbers and issue 13's targets."""
    learned = [r for r in rows if r["method"] == "learned" and r["denoise"] == "none"]
    if not learned:
        return
    L.append("### The learned method against FireNet (issue 13, part 3)\n")
    L.append("`reconstruct --method learned` (model card: "
             "`crates/chromadvs/src/reconstruct/learned/MODEL_CARD.md`; trained only on chromadvs' own "
             "simulation of scikit-image's sample images and procedural scenes, never on video) on the rows "
             "above, beside FireNet's numbers on the same events as issue 13 measured them (its authors' "
             "code, colour by CFA sub-images; not rerun here), and the issue's target (SSIM ≥ FireNet + 0.05, "
             "ΔE00 ≤ 0.85 × FireNet's).\n")
    L.append("| pixels | learned SSIM | learned ΔE00 | best other method (SSIM / ΔE00) | FireNet SSIM / ΔE00 | "
             "target SSIM ≥ / ΔE00 ≤ | met |")
    L.append("|---|---|---|---|---|---|---|")
    for r in learned:
        fs, fd = FIRENET[r["realism"]]
        ts, td = fs + 0.05, 0.85 * fd
        others = [x for x in rows if x["realism"] == r["realism"] and x["method"] != "learned"]
        b = max(others, key=lambda x: x["ssim"])
        missed = [name for name, ok in (("SSIM", r["ssim"] >= ts), ("ΔE00", r["de"] <= td)) if not ok]
        met = f"no: {', '.join(missed)}" if missed else "yes"
        L.append(f"| {r['realism']} | {r['ssim']:.3f} | {r['de']:.2f} | {b['method']}"
                 f"{' + denoise' if b['denoise'] != 'none' else ''} {b['ssim']:.3f} / {b['de']:.2f} | "
                 f"{fs:.2f} / {fd:.1f} | {ts:.2f} / {td:.1f} | {met} |")
    L.append("")


def fmt(v, digits):
    return "∞" if v is None else f"{v:.{digits}f}"


def main():
    root = pathlib.Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chromadvs", default=str(root / "target/release/chromadvs"))
    ap.add_argument("--work", default="/tmp/chromadvs-quality")
    ap.add_argument("--output", default=str(root / "QUALITY.md"))
    ap.add_argument("--duration", type=float, default=0.6)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report from WORK/results.json of an earlier run, without running anything")
    a = ap.parse_args()
    work = pathlib.Path(a.work)
    if a.report_only:
        saved = json.loads((work / "results.json").read_text())
        d = saved["denoise"]
        write_report(a, saved["rows"], saved["total_s"], saved["video_rows"], (d["counts"], d["rows"]))
        return
    exe = a.chromadvs
    if not pathlib.Path(exe).exists():
        sys.exit(f"quality.py: {exe} not found; run `cargo build --release` first")
    work.mkdir(parents=True, exist_ok=True)

    rows = []  # dicts
    t_start = time.perf_counter()
    for sensor, size in SENSORS.items():
        for scene in SCENES:
            for realism in REALISMS:
                case = work / f"{scene}-{sensor}-{realism}"
                truth, events = case / "truth", case / "events.aedat4"
                _, sim_s = run(
                    [exe, "simulate", f"stimulus:{scene}", "--sensor", sensor, "--size", size,
                     "--duration", str(a.duration), "--realism", realism, "--seed", str(a.seed),
                     "--aps-fps", str(APS_FPS), "--save-frames", str(truth), "-o", str(events), "-q"],
                    "simulate",
                )
                info, _ = run([exe, "info", str(events), "--json"], "info")
                n_events = json.loads(info)["events"]
                for protocol, flags in PROTOCOLS.items():
                    for method in METHODS:
                        recon = case / f"{method}-{protocol}"
                        _, rec_s = run(
                            [exe, "reconstruct", str(events), "-o", str(recon), "--method", method, "-q",
                             *flags(truth, method)],
                            "reconstruct",
                        )
                        cmd = [exe, "eval", "--truth", str(truth), "--recon", str(recon), "--json", "-q"]
                        if scene == "checker":
                            cmd.append("--checker")
                        out, _ = run(cmd, "eval")
                        o = json.loads(out)["overall"]
                        rows.append(dict(scene=scene, sensor=sensor, realism=realism, protocol=protocol,
                                         method=method, events=n_events, psnr=o["psnr"], ssim=o["ssim"],
                                         de=o["delta_e00_mean"], patches=o.get("patches"),
                                         patches_mean=o.get("patches_delta_e00_mean"),
                                         frames=o["frames_matched"], rec_s=rec_s, sim_s=sim_s))
                        print(f"{scene:8} {sensor:15} {realism:8} {protocol:6} {method:14} "
                              f"PSNR {fmt(o['psnr'], 2):>6} SSIM {o['ssim']:.3f} dE00 {o['delta_e00_mean']:.2f}",
                              file=sys.stderr)
    video_rows = natural_video(a, exe, work)
    import denoise_quality
    counts, drows = denoise_quality.measure(exe, work / "denoise", 1.0, a.seed)
    total_s = time.perf_counter() - t_start
    (work / "results.json").write_text(json.dumps({"rows": rows, "total_s": total_s, "seed": a.seed,
                                                   "duration": a.duration, "video_rows": video_rows,
                                                   "denoise": {"counts": counts, "rows": drows}}, indent=1))
    write_report(a, rows, total_s, video_rows, (counts, drows))


def methods_of(exe):
    """The reconstruction methods the built chromadvs has: the analytic three, and `learned` once it
    exists (issue 13, part 3)."""
    out, _ = run([exe, "reconstruct", "--help"], "reconstruct --help")
    return METHODS + (["learned"] if "learned" in out else [])


def grid_columns(rows):
    """The runs shown in the example grid: every method as it is, and the method with the best raw
    SSIM among the denoised runs (all of them would make the picture too large to commit)."""
    plain = [r for r in rows if r["denoise"] == "none"]
    denoised = [r for r in rows if r["denoise"] != "none"]
    return plain + ([max(denoised, key=lambda r: r["ssim"])] if denoised else [])


def natural_video(a, exe, work):
    """Carphone, blind start, every method without and with denoising; one dict per run."""
    if not VIDEO.exists():
        sys.exit(f"quality.py: {VIDEO} not found (the shared data, ../shared relative to the repository)")
    rows = []
    for realism in REALISMS:
        case = work / f"carphone-{realism}"
        truth, events = case / "truth", case / "events.aedat4"
        _, sim_s = run([exe, "simulate", str(VIDEO), "--sensor", VIDEO_SENSOR, "--realism", realism,
                        "--seed", str(a.seed), "--save-frames", str(truth), "-o", str(events), "-q"], "simulate")
        for method in methods_of(exe):
            for variant, flags in VIDEO_VARIANTS:
                recon = case / f"{method}-{variant}"
                summary = case / f"{method}-{variant}.json"
                # The learned method has no initial frame (it refuses --init); the others start grey.
                start = [] if method == "learned" else ["--init", "gray"]
                _, rec_s = run([exe, "reconstruct", str(events), "-o", str(recon), "--method", method,
                                *start, "--frame-times", str(truth / "timestamps.txt"), *flags,
                                "--summary-json", str(summary), "-q"], "reconstruct")
                out, _ = run([exe, "eval", "--truth", str(truth), "--recon", str(recon), "--json", "-q",
                              "--fit-luma"], "eval")
                o = json.loads(out)["overall"]
                rep = json.loads(summary.read_text())
                left_out = {d["stage"]: d["events"] for d in rep["dropped"] if d["events"]}
                rows.append(dict(realism=realism, method=method, denoise=variant, psnr=o["psnr"],
                                 ssim=o["ssim"], de=o["delta_e00_mean"], fit=o["luma_fit"],
                                 frames=o["frames_matched"], truth_frames=o["truth_frames"],
                                 events=rep["events_read"], used=rep["events_used"], left_out=left_out,
                                 rec_s=rec_s, sim_s=sim_s, recon=str(recon), truth=str(truth)))
                print(f"carphone {realism:8} {method:14} denoise {variant:8} SSIM {o['ssim']:.3f} "
                      f"dE00 {o['delta_e00_mean']:.2f} fitted SSIM {o['luma_fit']['ssim']:.3f}", file=sys.stderr)
    grid_cells = []
    for realism in REALISMS:
        mine = grid_columns([r for r in rows if r["realism"] == realism])
        for k in GRID_FRAMES:
            name = f"frames/{k:06d}.png"
            grid_cells.append([str(pathlib.Path(mine[0]["truth"]) / name)]
                              + [str(pathlib.Path(r["recon"]) / name) for r in mine])
    out = ROOT / GRID
    out.parent.mkdir(exist_ok=True)
    import pngrid
    pngrid.grid(out, grid_cells)
    return rows


def write_report(a, rows, total_s, video_rows, denoise):
    L = []
    L.append("# Reconstruction quality\n")
    L.append("Produced by `scripts/quality.py` (after `cargo build --release`); rerunning it rewrites this file")
    L.append(f"with the same numbers (every simulation is seeded, `--seed {a.seed}`). The run took "
             f"{total_s:.0f} s on the project's 2-core machine.\n")
    L.append(f"Scenes: the paper's stimuli `stimulus:rainbow`, `stimulus:blobs` and the moving ColorChecker "
             f"`stimulus:checker`, {a.duration} s each, at each sensor's full size (sdavis192 188×192 RGBW, "
             "davis346-color 346×260 RGGB); `ideal` pixels (the paper's model) and `--realism typical` "
             "(threshold mismatch, refractory period, photoreceptor low-pass, leak, shot noise and hot pixels, "
             "all on). Output frames every 2 ms; every frame is scored against the simulator's ground truth "
             "(`--save-frames`) by `chromadvs eval`: PSNR and SSIM of luma (EVREAL's protocol), mean "
             "CIEDE2000 (ΔE00) over all pixels, and for the chart the ΔE00 of each of the 24 patch means.\n")
    L.append("Three start protocols:\n")
    L.append("- **known start**: `--init truth/log/000000.npy --white-balance none --ccm sensor`, the paper's "
             "simulation protocol (the initial frame is known); colour comes from the sensor model's exact "
             "crosstalk inverse, so the remaining error is the method's.")
    L.append(f"- **APS start**: the event file (AEDAT 4) also holds {APS_FPS} frames/s 8-bit APS frames (10 ms "
             "exposure, 2 DN read noise); `--init aps --white-balance none --ccm sensor` starts from the first, "
             "and the complementary filter relaxes towards every frame (`--anchor frames`): the DAVIS case.")
    L.append("- **blind start**: `--init gray`, nothing known; the default colour pipeline (undo QE, the "
             "sensor model's channel crosstalk undone, then the paper's grey world Eq. 2 and W scaling Eq. 3). "
             "Events only carry changes, so "
             "what never changes cannot be recovered by any method: expect low numbers.\n")

    def table(protocol):
        L.append("| scene | sensor | pixels | events | method | PSNR dB | SSIM | ΔE00 mean | chart patches ΔE00 mean |")
        L.append("|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            if r["protocol"] != protocol:
                continue
            pm = "" if r["patches_mean"] is None else f"{r['patches_mean']:.2f}"
            L.append(f"| {r['scene']} | {r['sensor']} | {r['realism']} | {r['events']:,} | {r['method']} | "
                     f"{fmt(r['psnr'], 2)} | {r['ssim']:.3f} | {r['de']:.2f} | {pm} |")
        L.append("")

    for protocol, title in [("known", "Known start"), ("aps", "APS start"), ("blind", "Blind start")]:
        L.append(f"## {title}\n")
        table(protocol)

    # Verdict: on noisy (typical) data, do poisson and complementary beat naive?
    L.append("## Do the computational and complementary methods beat naive on noisy data?\n")
    L.append("Per noisy (`typical`) case, each method against naive under the same protocol "
             "(better = higher PSNR and SSIM, lower ΔE00, and for the chart a lower mean patch ΔE00):\n")
    L.append("| protocol | scene | sensor | method | ΔPSNR dB vs naive | ΔSSIM | ΔΔE00 | Δ chart patch ΔE00 | beats naive? |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    verdicts = []
    for r in rows:
        if r["realism"] != "typical" or r["method"] == "naive":
            continue
        n = next(x for x in rows if x["realism"] == "typical" and x["method"] == "naive"
                 and x["scene"] == r["scene"] and x["sensor"] == r["sensor"] and x["protocol"] == r["protocol"])
        dp = (r["psnr"] or 99) - (n["psnr"] or 99)
        ds = r["ssim"] - n["ssim"]
        dd = r["de"] - n["de"]
        checks = {"PSNR": dp > 0, "SSIM": ds > 0, "ΔE00": dd < 0}
        dpatch = ""
        if r["patches_mean"] is not None and n["patches_mean"] is not None:
            d = r["patches_mean"] - n["patches_mean"]
            checks["chart patch ΔE00"] = d < 0
            dpatch = f"{d:+.2f}"
        wins = sum(checks.values())
        lost = ", ".join(k for k, v in checks.items() if not v)
        verdict = "yes" if wins == len(checks) else ("no" if wins == 0 else f"partly: not on {lost}")
        verdicts.append((r, verdict))
        L.append(f"| {r['protocol']} | {r['scene']} | {r['sensor']} | {r['method']} | {dp:+.2f} | {ds:+.3f} | "
                 f"{dd:+.2f} | {dpatch} | {verdict} |")
    L.append("")
    not_yes = [f"{r['method']} on {r['scene']}/{r['sensor']} ({r['protocol']} start): {v}"
               for r, v in verdicts if v != "yes"]
    if not_yes:
        L.append("Where they do **not** beat naive on every metric:\n")
        for s in not_yes:
            L.append(f"- {s}")
        L.append("")
    else:
        L.append("They beat naive on every noisy case, on every metric.\n")
    blind = [r for r in rows if r["protocol"] == "blind"]
    if blind:
        ps = [r["psnr"] for r in blind if r["psnr"] is not None]
        des = [r["de"] for r in blind]
        L.append(f"With a blind start every method stays poor (PSNR {min(ps):.1f}–{max(ps):.1f} dB, ΔE00 "
                 f"{min(des):.1f}–{max(des):.1f}): the gains there are real but small next to what the missing "
                 "initial frame costs.\n")

    # On ideal data naive is bounded by the quantisation alone; say where the others lose to it.
    L.append("## On noise-free (`ideal`) data\n")
    L.append("Naive integration from a known frame is limited only by the threshold quantisation (the test "
             "`naive_from_the_true_initial_frame_is_within_one_threshold` holds every pixel of every frame "
             "within one threshold), so the other methods have little to gain there and can lose:\n")
    worse = []
    for r in rows:
        if r["realism"] != "ideal" or r["method"] == "naive" or r["protocol"] == "blind":
            continue
        n = next(x for x in rows if x["realism"] == "ideal" and x["method"] == "naive"
                 and x["scene"] == r["scene"] and x["sensor"] == r["sensor"] and x["protocol"] == r["protocol"])
        dp = (r["psnr"] or 99) - (n["psnr"] or 99)
        dd = r["de"] - n["de"]
        if dp < 0 or dd > 0:
            worse.append(f"- {r['method']} on {r['scene']}/{r['sensor']} ({r['protocol']} start): "
                         f"{dp:+.2f} dB PSNR, {dd:+.2f} ΔE00 against naive")
    if worse:
        L.append("Cases where a method is worse than naive on PSNR or ΔE00:\n")
        L.extend(worse)
        L.append("")
    else:
        L.append("No method is worse than naive on ideal data.\n")

    # Per-patch tables for the chart, one per protocol.
    short = {"sdavis192": "SD", "davis346-color": "D346", "ideal": "ideal", "typical": "typ",
             "naive": "naive", "poisson": "pois", "complementary": "comp"}
    for protocol in PROTOCOLS:
        charts = [r for r in rows if r["scene"] == "checker" and r["patches"] and r["protocol"] == protocol]
        if not charts:
            continue
        L.append(f"## ColorChecker, {protocol} start: ΔE00 of each patch\n")
        L.append("Columns: sensor (SD = sdavis192, D346 = davis346-color), pixels (ideal, typ = typical), method "
                 "(naive, pois = poisson, comp = complementary). Each value is the patch's ΔE00 averaged over "
                 "the frames.\n")
        L.append("| patch | " + " | ".join(f"{short[r['sensor']]} {short[r['realism']]} {short[r['method']]}"
                                         for r in charts) + " |")
        L.append("|---|" + "---|" * len(charts))
        for i, patch in enumerate(charts[0]["patches"]):
            cells = []
            for r in charts:
                v = r["patches"][i]["delta_e00"]
                cells.append("–" if v is None else f"{v:.1f}")
            L.append(f"| {i + 1} {patch['name']} | " + " | ".join(cells) + " |")
        L.append("")
    video_report(L, a, video_rows)
    import denoise_quality
    L.extend(denoise_quality.markdown(*denoise, 1.0, a.seed))
    out = pathlib.Path(a.output)
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text("\n".join(L))
    tmp.replace(out)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
