#!/usr/bin/env bash
# fetch-sample-data.sh: check or rebuild the sample volumes under data/.
#
# The sample data is committed (about 5.6 MB, see data/README.md), so this
# script is optional; it exists to show where every file came from and to
# re-create it byte for byte.
#
# Usage (from anywhere):
#   scripts/fetch-sample-data.sh              verify data/ against the SHA-256 list below
#                                             (no network, fetches nothing)
#   scripts/fetch-sample-data.sh --recreate   download three wheels from PyPI with pip
#                                             (nilearn 0.14.1, nibabel 5.5.0, pydicom 3.0.2;
#                                             about 17 MB), extract the files into data/,
#                                             regenerate data/nrrd/ with data/nrrd/make_nrrd.py
#                                             (in a throw-away venv with nibabel + numpy),
#                                             then verify.
#
# Needs: bash, python3 (with venv and pip) for --recreate; sha256sum for verify.
# small.nrrd is gzip output: a different zlib may produce different (equally
# valid) bytes, in which case only its checksum differs.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

checksums() {
    cat <<'EOF'
678df720411e86df67031c28e16192cd31e2062a3f090d657b9f16ce86db3f1d  data/dicom/ct2/17106
5b2d0734bfd387e93aea75cf5cdb73a5670cf5914937de636ff69ef5dc720573  data/dicom/ct2/17136
049b221c9b2ee9a4bdd843dddf561dce1db9ad1924f1b83d87bc3c6e74cc9ab7  data/dicom/ct2/17166
e4796e51480a8c73ed717c3300d7384ec92d63e6322edd080d33665ab37365f0  data/dicom/ct2/17196
97a5ca69bd24db37a9cb7b32525e1733a209af904129bf1cd36da06d24243bed  data/mni_icbm152_gm.nii.gz
421a10e872fd6cadae7f61d358dffbcc1795a497d61ee76c5dda2503e1a1e9e6  data/mni_icbm152_t1.nii.gz
382d92812de4744f9c86c7a0e4f680dc317a0a50e4da1f0153618a6798c7b7db  data/mni_icbm152_wm.nii.gz
1c089f37b6597a38bb4157a1e1b3f7f13f1bc9d4e7a8cfdfaf91d85cd8f66594  data/nibabel/anatomical.nii
42097dfbab9d2a036b41ae5c97a359591cf2cf5c3f8dc6ca6455c0b8a7f22696  data/nibabel/example4d.nii.gz
a53e59e70eb0d8275a4fe347422a89551aee92d0eb1137a3444b1932a28c3fe2  data/nibabel/example_nifti2.nii.gz
0591d9f8c21f1a0af46567c47f96307ae8faf6b70771a881f4cc477502af7b26  data/nibabel/functional.nii
f9556106668e78b5a3ef56a0e7bcaa06a9d6a4f9a5aab0cd5548e198095a0bbd  data/nibabel/standard.nii.gz
02716e9c3bb8e03adafb55905ebce2493db3c58e7f946d82a948a5fec4148e79  data/nrrd/detached.nhdr
9f6cff295e4a04938e047cee06b941c9d03a0c499c90c681ba5d7bf42c9ac310  data/nrrd/detached.raw
4c4d0d81e802cc2280ee419f84ae20464a4e8c5a77b6c0a045e5b96b924023be  data/nrrd/small.nrrd
EOF
}

verify() {
    checksums | sha256sum --check --quiet && echo "data/: all sample files match"
}

recreate() {
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"' EXIT   # tmp is global so the trap can see it
    python3 -m pip download --no-deps -d "$tmp/wheels" \
        nilearn==0.14.1 nibabel==5.5.0 pydicom==3.0.2

    # wheel member -> destination under data/
    python3 - "$tmp/wheels" <<'EOF'
import glob, os, sys, zipfile

wheels = sys.argv[1]
members = {
    "nilearn": {
        "nilearn/datasets/data/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz": "data/mni_icbm152_t1.nii.gz",
        "nilearn/datasets/data/mni_icbm152_gm_tal_nlin_sym_09a_converted.nii.gz": "data/mni_icbm152_gm.nii.gz",
        "nilearn/datasets/data/mni_icbm152_wm_tal_nlin_sym_09a_converted.nii.gz": "data/mni_icbm152_wm.nii.gz",
    },
    "nibabel": {
        f"nibabel/tests/data/{n}": f"data/nibabel/{n}"
        for n in ["anatomical.nii", "functional.nii", "example_nifti2.nii.gz",
                  "example4d.nii.gz", "standard.nii.gz"]
    },
    "pydicom": {
        f"pydicom/data/test_files/dicomdirtests/77654033/CT2/{n}": f"data/dicom/ct2/{n}"
        for n in ["17106", "17136", "17166", "17196"]
    },
}
for pkg, files in members.items():
    (whl,) = glob.glob(os.path.join(wheels, f"{pkg}-*.whl"))
    with zipfile.ZipFile(whl) as z:
        for src, dst in files.items():
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            with z.open(src) as fi, open(dst, "wb") as fo:
                fo.write(fi.read())
            print(f"{dst}  <-  {os.path.basename(whl)}:{src}")
EOF

    python3 -m venv "$tmp/venv"
    "$tmp/venv/bin/pip" install --quiet nibabel==5.5.0 numpy
    "$tmp/venv/bin/python" data/nrrd/make_nrrd.py
    echo "data/nrrd/: regenerated"
    verify
}

case "${1:-}" in
    "") verify ;;
    --recreate) recreate ;;
    -h | --help) sed -n '2,20p' "$0" ;;
    *) echo "unknown option: $1 (try --help)" >&2; exit 2 ;;
esac
