#!/usr/bin/env bash
# Installs what headless rendering needs on a fresh Debian/Ubuntu machine: Mesa's software
# Vulkan (lavapipe) and the Vulkan loader — the console's screenshot tests and
# `spirit-console --headless` render with it when there is no GPU and no display —, Mesa's EGL
# and GL drivers (llvmpipe: the console's GL path), Xvfb and ImageMagick (the console's windowed
# test runs the real binary in an X window and screenshots it), and Chromium, which the XR
# bridge's test drives headless to check the WebXR page.
set -euo pipefail

icd_present() {
    ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1 && ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'
}

chromium_present() {
    command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1
}

window_present() {
    command -v Xvfb >/dev/null 2>&1 && command -v import >/dev/null 2>&1 \
        && ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0'
}

if icd_present && chromium_present && window_present; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup-headless: lavapipe (Mesa software Vulkan) or chromium is missing and this is not a Debian-like system;" >&2
    echo "install your distribution's Mesa Vulkan drivers, Vulkan loader and Chromium, then rerun" >&2
    exit 1
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        sudo="sudo"
    else
        echo "setup-headless: need root (or sudo) to install libvulkan1 mesa-vulkan-drivers chromium" >&2
        exit 1
    fi
fi
echo "== installing libvulkan1 mesa-vulkan-drivers libegl1 libegl-mesa0 libgl1-mesa-dri xvfb imagemagick chromium"
$sudo apt-get update -qq || true
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
    libvulkan1 mesa-vulkan-drivers libegl1 libegl-mesa0 libgl1-mesa-dri xvfb xauth imagemagick \
    chromium fonts-dejavu-core
icd_present || { echo "setup-headless: lavapipe still not found after installing" >&2; exit 1; }
chromium_present || { echo "setup-headless: chromium still not found after installing" >&2; exit 1; }
window_present || { echo "setup-headless: Xvfb, ImageMagick's import or Mesa's EGL still not found after installing" >&2; exit 1; }
