#!/usr/bin/env bash
# Point-to-plane ICP beside Open3D 0.20 and small_gicp, and global registration (RANSAC + ICP)
# beside Open3D, on generated scenes (issue #19), in one run:
#   bash scripts/bench-peers.sh [DIR]
# The Rust benches write the cases and spirit's figures to DIR (default target/peer-scenes); the
# peers then run on the same files. The peers' venv is target/peers-venv (or $PEERS_VENV).
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-target/peer-scenes}
venv=${PEERS_VENV:-target/peers-venv}
# Open3D's wheel links libusb (its RealSense support) and libgomp.
if ! ldconfig -p | grep -q 'libusb-1.0.so.0' || ! ldconfig -p | grep -q 'libgomp.so.1'; then
    apt-get install -y -q libusb-1.0-0 libgomp1 > /dev/null
fi
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "open3d-cpu==0.20.*" small_gicp numpy
fi
cargo bench -p spirit-core --bench icp_scenes -- "$dir"
"$venv/bin/python" core/benches/peers.py --scenes "$dir"
cargo bench -p spirit-core --bench global_scenes -- "$dir"
"$venv/bin/python" core/benches/peers.py --global "$dir"
