#!/usr/bin/env bash
# Installs what headless rendering needs on a fresh Debian/Ubuntu machine: Mesa's software
# Vulkan (lavapipe) and the Vulkan loader. The console's screenshot tests and
# `spirit-console --headless` render with it when there is no GPU and no display.
set -euo pipefail

icd_present() {
    ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1 && ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'
}

if icd_present; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup-headless: lavapipe (Mesa software Vulkan) is missing and this is not a Debian-like system;" >&2
    echo "install your distribution's Mesa Vulkan drivers and Vulkan loader, then rerun" >&2
    exit 1
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        sudo="sudo"
    else
        echo "setup-headless: need root (or sudo) to install libvulkan1 mesa-vulkan-drivers" >&2
        exit 1
    fi
fi
echo "== installing libvulkan1 mesa-vulkan-drivers (software Vulkan for headless rendering)"
$sudo apt-get update -qq || true
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends libvulkan1 mesa-vulkan-drivers
icd_present || { echo "setup-headless: lavapipe still not found after installing" >&2; exit 1; }
