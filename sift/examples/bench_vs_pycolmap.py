#!/usr/bin/env python3
"""Times `sherd features` / `sherd match` against pycolmap 4.2.1 (CPU) in one run, same images,
same thread count, and prints wall and CPU ratios plus peak memory.

usage: bench_vs_pycolmap.py SHERD_BINARY IMAGE_DIR [THREADS]
"pycolmap match" skips geometric verification (as `sherd match --no-verify`);
"pycolmap match+gv" is pycolmap's default match_exhaustive, verification included (as the
default `sherd match`, which writes two_view_geometries too).
"""
import os, resource, subprocess, sys, tempfile, time

sherd, images = sys.argv[1], sys.argv[2]
threads = int(sys.argv[3]) if len(sys.argv) > 3 else 2
work = tempfile.mkdtemp(prefix="bench_sift_")

PYCOLMAP = r'''
import sys, time, pycolmap
db, images, threads, stage = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
if stage == "extract":
    eo = pycolmap.FeatureExtractionOptions()
    eo.num_threads = threads
    eo.use_gpu = False
    ro = pycolmap.ImageReaderOptions()
    ro.camera_model = "SIMPLE_RADIAL"
    pycolmap.extract_features(db, images, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=ro, extraction_options=eo,
                              device=pycolmap.Device.cpu)
else:
    mo = pycolmap.FeatureMatchingOptions()
    mo.num_threads = threads
    mo.use_gpu = False
    mo.skip_geometric_verification = stage == "match_only"
    pycolmap.match_exhaustive(db, matching_options=mo, device=pycolmap.Device.cpu)
'''

def timed(cmd):
    """Wall time, CPU time (user+sys) and peak RSS (MiB) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, _, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    out, err = p.communicate()
    cpu = ru.ru_utime + ru.ru_stime
    return wall, cpu, ru.ru_maxrss / 1024.0, out.strip().splitlines()[-1:] if out else err.strip().splitlines()[-1:]

py_db, our_db = os.path.join(work, "py.db"), os.path.join(work, "ours.db")
rows = []
rows.append(("pycolmap extract", *timed([sys.executable, "-c", PYCOLMAP, py_db, images, str(threads), "extract"])))
rows.append(("sherd features", *timed([sherd, "--threads", str(threads), "features", "--images", images, "--database", our_db])))
import shutil
shutil.copy(py_db, py_db + ".copy")
rows.append(("pycolmap match", *timed([sys.executable, "-c", PYCOLMAP, py_db, images, str(threads), "match_only"])))
rows.append(("pycolmap match+gv", *timed([sys.executable, "-c", PYCOLMAP, py_db + ".copy", images, str(threads), "match"])))
shutil.copy(our_db, our_db + ".copy")
rows.append(("sherd match", *timed([sherd, "--threads", str(threads), "match", "--no-verify", "--database", our_db])))
rows.append(("sherd match+gv", *timed([sherd, "--threads", str(threads), "match", "--database", our_db + ".copy"])))
for name, wall, cpu, rss, msg in rows:
    print(f"{name:18s} wall {wall:7.2f} s  cpu {cpu:7.2f} s  peak {rss:7.0f} MiB  {msg}")
for stage, a, b in (("extraction", 1, 0), ("matching", 4, 2), ("matching+gv", 5, 3)):
    print(f"{stage}: sherd/pycolmap wall {rows[a][1] / rows[b][1]:.3f}, cpu {rows[a][2] / rows[b][2]:.3f}")
