#!/usr/bin/env python3
"""Times SIFT extraction alone: pycolmap 4.2.1 (CPU) and one or more builds of our
`features_digest` example, in one run, same images, same thread count; prints wall and CPU
(user+sys) times, the ratios to pycolmap, and whether the builds' feature digests agree.

usage: bench_extract_vs_pycolmap.py IMAGE_DIR THREADS FEATURES_DIGEST_BINARY [MORE ...]
(build with `cargo build --release -p sherd-sift --example features_digest`).
"""
import os, subprocess, sys, tempfile, time

images, threads, binaries = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
work = tempfile.mkdtemp(prefix="bench_extract_")

PYCOLMAP = r'''
import sys, pycolmap
db, images, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
eo = pycolmap.FeatureExtractionOptions()
eo.num_threads = threads
eo.use_gpu = False
ro = pycolmap.ImageReaderOptions()
ro.camera_model = "SIMPLE_RADIAL"
pycolmap.extract_features(db, images, camera_mode=pycolmap.CameraMode.SINGLE,
                          reader_options=ro, extraction_options=eo, device=pycolmap.Device.cpu)
'''

def timed(cmd):
    """Wall time, CPU time (user+sys) and stdout of one child process."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    _, _, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    out = p.stdout.read()
    return wall, ru.ru_utime + ru.ru_stime, out

py_wall, py_cpu, _ = timed([sys.executable, "-c", PYCOLMAP, os.path.join(work, "py.db"), images, str(threads)])
print(f"pycolmap extract     wall {py_wall:7.2f} s  cpu {py_cpu:7.2f} s")
digests = []
for b in binaries:
    wall, cpu, out = timed([b, images, str(threads)])
    digests.append([l.split(",")[:2] for l in out.splitlines() if "digest" in l])
    print(f"{b:20s} wall {wall:7.2f} s  cpu {cpu:7.2f} s  ratio to pycolmap: wall {wall / py_wall:.3f}, cpu {cpu / py_cpu:.3f}")
if len(digests) > 1:
    print("features identical across builds:", all(d == digests[0] for d in digests))
