#!/usr/bin/env python3
"""A simulated acquisition for `sherd watch` (issue 16's bars).

Copies a capture's photos into a watched folder at a steady rate (each written under a hidden
name and renamed into place, as a camera tool does), ends the capture with `capture.done`
right after the last photo, and reports:
- the time from the last photo to the finished sparse model (the watcher's exit with
  --sparse-only, measured here from the rename of the last photo);
- every photo registered, the per-photo work at the start and at the end of the capture;
- the model against the truth (capture's truth/sparse) and against a batch `sherd run` on the
  same photos (`--last-stage 02_sparse`), both with `sherd model compare`;
- optionally (--kill-at K) a kill -9 of the watcher after K photos and a restart.

    python3 benches/watch_acquisition.py --capture CAP/artefact --interval 2 --work /tmp/watch
Make the captures with `sherd demo --elevations 8 --azimuths 24 --capture-only -o CAP`
(192 photos) or `sherd demo --capture d53 --capture-only -o CAP` (216 x 45 MP).
"""

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path


def compare(sherd, reference, model, threads):
    out = subprocess.run(
        [sherd, "model", "compare", "--json", "--threads", str(threads), str(reference), str(model)],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out)


def start_watch(args, live, out):
    cmd = [args.sherd, "--threads", str(args.threads), "watch", str(live), "-o", str(out),
           "--sparse-only", "--json"]
    log = open(out.parent / (out.name + ".log"), "a")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--capture", type=Path, required=True, help="artefact folder with images/ (and hsi/, truth/)")
    ap.add_argument("--interval", type=float, default=2.0, help="seconds between two photos")
    ap.add_argument("--work", type=Path, default=Path("/tmp/sherd_watch_acq"))
    ap.add_argument("--sherd", default=str(Path(__file__).resolve().parents[1] / "target/release/sherd"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--kill-at", type=int, default=0, help="kill -9 the watcher after this many photos, then restart it")
    ap.add_argument("--no-batch", action="store_true", help="skip the batch run")
    args = ap.parse_args()

    photos = sorted(p for p in (args.capture / "images").iterdir() if not p.name.startswith("."))
    if args.work.exists():
        shutil.rmtree(args.work)
    live = args.work / "artefact"
    (live / "images").mkdir(parents=True)
    for extra in ["hsi", "sherd.toml", "bbox.json", "robot.json"]:
        src = args.capture / extra
        if src.is_dir():
            shutil.copytree(src, live / extra)
        elif src.is_file():
            shutil.copy(src, live / extra)
    out = args.work / "watch_out"
    out.mkdir()
    proc = start_watch(args, live, out)
    time.sleep(1.0)
    t0 = time.monotonic()
    restarted = False
    for k, photo in enumerate(photos):
        target = live / "images" / photo.name
        tmp = live / "images" / ("." + photo.name + ".part")
        shutil.copyfile(photo, tmp)
        os.rename(tmp, target)
        t_last = time.monotonic()
        if args.kill_at and k + 1 == args.kill_at and not restarted:
            time.sleep(args.interval / 2)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            print(f"killed the watcher after photo {k + 1}; restarting", flush=True)
            proc = start_watch(args, live, out)
            restarted = True
        if k + 1 < len(photos):
            time.sleep(max(0.0, t0 + (k + 1) * args.interval - time.monotonic()))
    (live / "images" / "capture.done").touch()
    stdout, _ = proc.communicate()
    t_model = time.monotonic()
    if proc.returncode != 0:
        print(f"sherd watch failed ({proc.returncode}); log: {out.parent / (out.name + '.log')}")
        sys.exit(1)
    summary = json.loads(stdout)
    watch = summary["watch"]
    per_photo = watch["seconds_per_photo"]
    model = out / "02_sparse" / "model"
    info = json.loads(subprocess.run([args.sherd, "model", "info", "--json", str(model)],
                                     check=True, capture_output=True, text=True).stdout)
    report = {
        "photos": len(photos),
        "interval_s": args.interval,
        "seconds_from_last_photo_to_model": t_model - t_last,
        "watcher_own_measure_s": watch["seconds_to_model_after_last_photo"],
        "registered": info.get("registered_images"),
        "images": info.get("images"),
        "per_photo_s": {
            "first_20_mean": statistics.mean(per_photo[:20]) if per_photo else None,
            "last_20_mean": statistics.mean(per_photo[-20:]) if per_photo else None,
            "max": max(per_photo) if per_photo else None,
            "over_interval": sum(1 for t in per_photo if t > args.interval),
        },
        "killed_and_restarted": restarted,
    }
    truth = args.capture / "truth" / "sparse"
    if truth.is_dir():
        c = compare(args.sherd, truth, model, args.threads)
        report["watch_vs_truth_rotation_deg"] = c["rotation_error_deg"]["mean"]
    if not args.no_batch:
        batch_out = args.work / "batch_out"
        t = time.monotonic()
        subprocess.run([args.sherd, "--threads", str(args.threads), "run", str(live), "-o", str(batch_out),
                        "--last-stage", "02_sparse"], check=True, capture_output=True)
        report["batch_sparse_seconds"] = time.monotonic() - t
        batch_model = batch_out / "02_sparse" / "model"
        c = compare(args.sherd, batch_model, model, args.threads)
        report["watch_vs_batch_rotation_deg"] = c["rotation_error_deg"]["mean"]
        report["watch_vs_batch_centre_rel_extent"] = c["centre_error_rel_extent"]["mean"]
        if truth.is_dir():
            c = compare(args.sherd, truth, batch_model, args.threads)
            report["batch_vs_truth_rotation_deg"] = c["rotation_error_deg"]["mean"]
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
