"""np.argsort of the float64 little-endian keys in KEYS, written to OUT as int64.

usage: numpy_argsort.py KEYS OUT   (run with NPY_DISABLE_CPU_FEATURES for the portable sort)
"""
import sys

import numpy as np

keys = np.fromfile(sys.argv[1], dtype="<f8")
np.argsort(keys).astype("<i8").tofile(sys.argv[2])
