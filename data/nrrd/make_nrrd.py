#!/usr/bin/env python3
"""Make the NRRD test files in data/nrrd/ from two of the nibabel test images.

Run from the repository root (scripts/fetch-sample-data.sh does it for you):

    python3 data/nrrd/make_nrrd.py

Needs numpy and nibabel (5.5.0 was used). Output is deterministic (gzip mtime 0).

* small.nrrd      <- data/nibabel/anatomical.nii (int16, 33x41x25, big-endian NIfTI)
                     attached, gzip, little-endian, space left-posterior-superior:
                     the RAS affine from nibabel is converted to LPS (x and y negated),
                     so a reader that handles LPS->RAS gets nibabel's img.affine back.
* detached.nhdr   <- data/nibabel/example_nifti2.nii.gz (int16, 32x20x12x2, oblique)
  + detached.raw     detached raw big-endian data, space right-anterior-superior,
                     4th axis "none" (time).
"""
import gzip
import os

import nibabel as nib
import numpy as np

OUT = os.path.join("data", "nrrd")


def vec(v):
    return "(" + ",".join(repr(float(x)) for x in v) + ")"


def header(fields):
    lines = ["NRRD0004", "# Made by data/nrrd/make_nrrd.py (see data/README.md)"]
    lines += [f"{k}: {v}" for k, v in fields]
    return ("\n".join(lines) + "\n").encode("ascii")


def small():
    img = nib.load(os.path.join("data", "nibabel", "anatomical.nii"))
    data = np.asanyarray(img.dataobj.get_unscaled()).astype("<i2")
    lps = np.diag([-1.0, -1.0, 1.0, 1.0]) @ img.affine
    fields = [
        ("type", "short"),
        ("dimension", "3"),
        ("space", "left-posterior-superior"),
        ("sizes", " ".join(str(s) for s in data.shape)),
        ("space directions", " ".join(vec(lps[:3, c]) for c in range(3))),
        ("kinds", "domain domain domain"),
        ("endian", "little"),
        ("encoding", "gzip"),
        ("space origin", vec(lps[:3, 3])),
    ]
    body = gzip.compress(data.tobytes(order="F"), compresslevel=9, mtime=0)
    with open(os.path.join(OUT, "small.nrrd"), "wb") as f:
        f.write(header(fields) + b"\n" + body)


def detached():
    img = nib.load(os.path.join("data", "nibabel", "example_nifti2.nii.gz"))
    data = np.asanyarray(img.dataobj.get_unscaled()).astype(">i2")
    a = img.affine
    fields = [
        ("type", "int16"),
        ("dimension", "4"),
        ("space", "right-anterior-superior"),
        ("sizes", " ".join(str(s) for s in data.shape)),
        ("space directions", " ".join(vec(a[:3, c]) for c in range(3)) + " none"),
        ("kinds", "domain domain domain list"),
        ("endian", "big"),
        ("encoding", "raw"),
        ("space origin", vec(a[:3, 3])),
        ("data file", "detached.raw"),
    ]
    with open(os.path.join(OUT, "detached.nhdr"), "wb") as f:
        f.write(header(fields))
    with open(os.path.join(OUT, "detached.raw"), "wb") as f:
        f.write(data.tobytes(order="F"))


if __name__ == "__main__":
    small()
    detached()
