"""Oracle for the ENVI reader: loads a cube with Spectral Python and dumps it.

usage: spectral_dump.py HEADER DATA OUT
OUT gets the cube as float64 little-endian in (line, sample, band) order;
stdout gets one JSON line with the shape, wavelengths and interleave Spectral Python saw.
"""
import json
import sys

import numpy as np
import spectral

hdr, data, out = sys.argv[1:4]
img = spectral.envi.open(hdr, image=data)
arr = np.asarray(img.load(), dtype="<f8")
arr.tofile(out)
meta = img.metadata
wl = [float(w) for w in meta.get("wavelength", [])]
print(json.dumps({"shape": list(arr.shape), "wavelength": wl,
                  "interleave": meta.get("interleave", "").lower()}))
