#!/usr/bin/env bash
# fetch-real-ct.sh: fetch a real head CT into the git-ignored data-extra/ folder.
#
# The CT is "Cranium" (ProMED CT 0051), the example case of InVesalius, shipped
# by Debian's `invesalius-examples` package (GPL-2, © CTI Renato Archer; see
# /usr/share/doc/invesalius-examples/copyright inside the package). It is a
# 256 × 256 × 108 int16 volume in Hounsfield units (-1024 … 2986), 0.957 ×
# 0.957 × 1.5 mm. InVesalius stores it as a raw matrix inside its project file
# (a gzip'd tar); this script writes a detached NRRD header beside that matrix,
# so volgraph reads it with no conversion:
#
#   data-extra/invesalius/cranium.nhdr   (the header, written here)
#   data-extra/invesalius/matrix.dat     (14 155 776 bytes, from the package)
#
# Used by graphs/skull_peeling_ct.toml and the real-CT test in tests/integration/peeling.rs
# (which skip when the files are absent, and fail instead when CI is set; .ci/run
# runs this script before the tests). About 19 MB is downloaded once.
#
# Usage: scripts/fetch-real-ct.sh          (from anywhere; idempotent)
# Needs: apt-get (Debian) or curl; dpkg-deb, tar, sha256sum.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$root/data-extra/invesalius"
deb_name="invesalius-examples_3.1.99998-4_all.deb"
deb_sha256="f2f14bdfef6dc3812eafc5013d133c6c18370aaab5666b78d54af2e7db432f97"
matrix_sha256="d87fd5e6aaf2c4fdf4f3fe28ee3335192fc2464ed8e9682fc78530cb837938da"

if [ -f "$out/cranium.nhdr" ] && [ -f "$out/matrix.dat" ] \
    && echo "$matrix_sha256  $out/matrix.dat" | sha256sum --check --quiet 2>/dev/null; then
    echo "$out/cranium.nhdr: already there"
    exit 0
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
if command -v apt-get >/dev/null && apt-get download invesalius-examples=3.1.99998-4 >/dev/null 2>&1; then
    :
else
    curl -fsSLO "https://deb.debian.org/debian/pool/main/i/invesalius/$deb_name"
fi
echo "$deb_sha256  $deb_name" | sha256sum --check --quiet
dpkg-deb -x "$deb_name" pkg
mkdir project
tar -xzf pkg/usr/share/doc/invesalius-examples/examples/Cranium.inv3 -C project
matrix="$(find project -name matrix.dat)"
echo "$matrix_sha256  $matrix" | sha256sum --check --quiet

mkdir -p "$out"
cp pkg/usr/share/doc/invesalius-examples/copyright "$out/COPYRIGHT"
mv "$matrix" "$out/matrix.dat.part"
# main.plist of the project: matrix shape (slices, rows, columns) = 108 256 256,
# int16, spacing 0.95703119999999997 0.95703119999999997 1.5. The slice axis
# runs foot to head (the skull base is at slice 0); left-right is as stored.
cat >"$out/cranium.nhdr.part" <<'NHDR'
NRRD0004
# Cranium (ProMED CT 0051) from Debian invesalius-examples 3.1.99998-4, written by scripts/fetch-real-ct.sh
type: int16
dimension: 3
space: left-posterior-superior
sizes: 256 256 108
space directions: (0.9570312,0,0) (0,0.9570312,0) (0,0,1.5)
kinds: domain domain domain
endian: little
encoding: raw
space origin: (0,0,0)
data file: matrix.dat
NHDR
mv "$out/matrix.dat.part" "$out/matrix.dat"
mv "$out/cranium.nhdr.part" "$out/cranium.nhdr"
echo "$out/cranium.nhdr: written"
