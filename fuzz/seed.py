#!/usr/bin/env python3
"""Builds the seed corpora of the fuzz targets from committed files only.

fuzz/corpus/<target>/seed-* (git-ignored; libFuzzer adds what it finds
beside them). Files of one input are joined with the separator
volgraph::fuzzing::FILE_SEPARATOR.
"""
import glob
import gzip
import os
import random
import re
import struct

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEP = b"\n--volgraph-fuzz-file--\n"
MAX = 16 * 1024  # the volume targets' -max_len


def out(target, name, data):
    d = os.path.join(ROOT, "fuzz", "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "seed-" + name), "wb") as f:
        f.write(data)


def read(p):
    with open(os.path.join(ROOT, p), "rb") as f:
        return f.read()


graphs = sorted(glob.glob("graphs/*.toml", root_dir=ROOT)) + sorted(glob.glob("tests/in/**/*.toml", root_dir=ROOT, recursive=True))
graphs += ["examples/cohort/template.toml"]
for g in graphs:
    name = g.replace("/", "_")
    out("graph", name, read(g))
    out("case_roundtrip", name, read(g))

# param_value: [base index, target index (2 bytes), value text]; the target
# sorts its bases by file name, as glob does here.
values = [
    "0", "1", "-1", "0.5", "1e9", "-1e-9", "nan", "inf", "true", '"hot"', '"gray"', '"mr_head"', "[]", "[0.5, 0.5]",
    "[1, 2, 3]", "[0, 0, 0, 1]", "[[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]", "[[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]]",
    '[{ labels = [1], tf = "hot" }]', '"../data/x.nii.gz"', "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
    "[[0, 1, 0, 1, 1, 0, 0, 1]]", '"${wc}"',
]
rng = random.Random(7)
bases = sorted(glob.glob("graphs/*.toml", root_dir=ROOT))
for a in range(len(bases)):
    for i, v in enumerate(values):
        t = rng.randrange(65536)
        out("param_value", f"{a:02}-{i:02}", bytes([a, t >> 8, t & 255]) + v.encode())

# node_folder: [section byte: 0 kind, 1 preset, 2 colour map], manifest, SEP, body.
for m in sorted(glob.glob("nodes/*/*.toml", root_dir=ROOT)):
    section = m.split("/")[1]
    text = read(m)
    name = m.replace("/", "_")
    if section == "modalities":
        out("node_folder", name, b"\x01" + text)
    elif section == "colormaps":
        out("node_folder", name, b"\x02" + text)
    else:
        body = re.search(rb'^body\s*=\s*"([^"]+)"', text, re.M)
        if body is None:
            out("node_folder", name, b"\x00" + text)
            continue
        body_text = read(os.path.join(os.path.dirname(m), body.group(1).decode()))
        text = text[: body.start(1)] + b"body.wgsl" + text[body.end(1):]
        out("node_folder", name, b"\x00" + text + SEP + body_text)

# NIfTI: every committed file that fits, plus an .hdr/.img pair cut from a
# plain .nii, plus headers with only the first voxels (truncation paths).
for p in sorted(glob.glob("data/**/*.nii*", root_dir=ROOT, recursive=True)):
    data = read(p)
    name = p.replace("/", "_")
    if len(data) <= MAX:
        out("nifti", name, data)
    raw = gzip.decompress(data) if data[:2] == b"\x1f\x8b" else data
    out("nifti", name + "-head", raw[: min(len(raw), 352 + 4096)])
    # NIfTI-1 little-endian headers with the shape shrunk to 8×8×8 (one frame)
    # and the voxels that takes: a whole small volume from every header.
    if len(raw) >= 352 and struct.unpack("<i", raw[:4])[0] == 348:
        hdr = bytearray(raw[:352])
        hdr[40:56] = struct.pack("<8h", 3, 8, 8, 8, 1, 1, 1, 1)
        bitpix = struct.unpack("<h", raw[72:74])[0]
        off = int(struct.unpack("<f", raw[108:112])[0])
        body = raw[off: off + 512 * max(bitpix, 8) // 8]
        out("nifti", name + "-8cube", bytes(hdr) + raw[352:off] + body)
for p in ["data/nibabel/anatomical.nii", "data/nibabel/functional.nii"]:
    raw = read(p)
    hdr = bytearray(raw[:348])
    hdr[344:348] = b"ni1\x00"
    hdr[108:112] = struct.pack("<f", 0.0)  # a pair's .img starts at its first byte
    off = int(struct.unpack("<f", raw[108:112])[0])
    out("nifti", p.replace("/", "_") + "-pair", bytes(hdr) + SEP + raw[off:])

# NRRD: the attached sample and the detached pair.
out("nrrd", "small.nrrd", read("data/nrrd/small.nrrd"))
out("nrrd", "detached", read("data/nrrd/detached.nhdr") + SEP + read("data/nrrd/detached.raw"))
nh = read("data/nrrd/detached.nhdr")
for enc in [b"ascii", b"gzip"]:
    out("nrrd", "head-" + enc.decode(), nh.replace(b"data file: detached.raw\n", b"").replace(b"encoding: raw", b"encoding: " + enc) + b"\n1 2 3\n")

# DICOM: one slice, and series of two and of every committed slice.
slices = [read(p) for p in sorted(glob.glob("data/dicom/**/*", root_dir=ROOT, recursive=True)) if os.path.isfile(os.path.join(ROOT, p))]
for i, s in enumerate(slices):
    out("dicom", f"slice{i}", s)
out("dicom", "pair", slices[1] + SEP + slices[2])  # neighbours: the pair loads
out("dicom", "series", SEP.join(slices))
# Kept findings (fuzz/regressions/TARGET/) start every run too.
for target in sorted(os.listdir(os.path.join(ROOT, "fuzz", "regressions"))) if os.path.isdir(os.path.join(ROOT, "fuzz", "regressions")) else []:
    d = os.path.join(ROOT, "fuzz", "regressions", target)
    for name in sorted(os.listdir(d)):
        out(target, "regression-" + name, read(os.path.join("fuzz", "regressions", target, name)))

print("seeded", sum(len(os.listdir(os.path.join(ROOT, "fuzz", "corpus", t))) for t in os.listdir(os.path.join(ROOT, "fuzz", "corpus"))), "files")
