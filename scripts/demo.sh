#!/usr/bin/env bash
# Renders the demo case (graphs/demo.toml over the committed MNI data) to demo.png.
# On a machine without any Vulkan driver it installs Mesa's software driver
# (lavapipe) when run as root on Debian/Ubuntu, and otherwise says what to install.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-demo.png}"
has_icd() { compgen -G "/usr/share/vulkan/icd.d/*.json" >/dev/null || compgen -G "/etc/vulkan/icd.d/*.json" >/dev/null; }
if ! has_icd; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "No Vulkan driver found: installing Mesa's lavapipe (software Vulkan)." >&2
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
    else
        echo "No Vulkan driver found. Install one, e.g.: apt-get install -y mesa-vulkan-drivers libvulkan1" >&2
        exit 1
    fi
fi
cargo run --quiet -- render graphs/demo.toml -o "$out"
