#!/usr/bin/env python3
"""`sherd sparse` against pycolmap 4.2.1 (CPU) on the same images, in one run, same thread count.

usage: benches/sparse_vs_pycolmap.py SHERD_BINARY IMAGE_DIR [THREADS] [REFERENCE_MODEL]
Prints wall/CPU time and peak memory of each whole process and the ratio; with REFERENCE_MODEL
(e.g. ../shared/oracles/sceaux_castle/colmap-3.8) also `sherd model compare` of both results.
pycolmap runs extract_features + match_exhaustive + incremental_mapping (SIMPLE_RADIAL, one camera),
as in ../shared/oracles/README.md.
"""
import os, subprocess, sys, tempfile, time

sherd, images = sys.argv[1], sys.argv[2]
threads = int(sys.argv[3]) if len(sys.argv) > 3 else 2
reference = sys.argv[4] if len(sys.argv) > 4 else None
work = tempfile.mkdtemp(prefix="bench_sparse_")

PYCOLMAP = r'''
import os, sys, pycolmap
work, images, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
db = os.path.join(work, "py.db")
eo = pycolmap.FeatureExtractionOptions(); eo.num_threads = threads; eo.use_gpu = False
ro = pycolmap.ImageReaderOptions(); ro.camera_model = "SIMPLE_RADIAL"
pycolmap.extract_features(db, images, camera_mode=pycolmap.CameraMode.SINGLE, reader_options=ro,
                          extraction_options=eo, device=pycolmap.Device.cpu)
mo = pycolmap.FeatureMatchingOptions(); mo.num_threads = threads; mo.use_gpu = False
pycolmap.match_exhaustive(db, matching_options=mo, device=pycolmap.Device.cpu)
opts = pycolmap.IncrementalPipelineOptions(); opts.num_threads = threads
maps = pycolmap.incremental_mapping(db, images, os.path.join(work, "py_sparse"), options=opts)
best = max(maps.values(), key=lambda r: r.num_reg_images())
out = os.path.join(work, "py_model"); os.makedirs(out, exist_ok=True); best.write_text(out)
print(f"registered {best.num_reg_images()} images, {best.num_points3D()} points")
'''

def timed(cmd):
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    out, err = p.communicate()
    if status != 0:
        sys.exit(f"{cmd[0]} failed: {err.strip()[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, out.strip()

py = timed([sys.executable, "-c", PYCOLMAP, work, images, str(threads)])
# COLMAP's behaviour (principal point held, COLMAP's thresholds) against COLMAP.
ours = timed([sherd, "--threads", str(threads), "sparse", "--images", images, "-o", os.path.join(work, "sherd_model"),
              "--colmap-compatible"])
for name, (wall, cpu, rss, out) in (("pycolmap 4.2.1", py), ("sherd sparse", ours)):
    print(f"{name:15s} wall {wall:7.2f} s  cpu {cpu:7.2f} s  peak {rss:6.0f} MiB")
    for line in out.splitlines():
        print(f"    {line}")
print(f"sherd/pycolmap: wall {ours[0] / py[0]:.3f}, cpu {ours[1] / py[1]:.3f}")
if reference:
    for name, model in (("pycolmap", "py_model"), ("sherd", "sherd_model")):
        cmp = subprocess.run([sherd, "model", "compare", reference, os.path.join(work, model)],
                             capture_output=True, text=True).stdout
        keep = [l for l in cmp.splitlines() if l.startswith(("Registered", "Centre error / extent", "Rotation", "Mean repro"))]
        print(f"{name} vs {reference}:")
        for l in keep:
            print(f"    {l}")
