#!/usr/bin/env bash
# The README's test command: everything a fresh clone needs to check itself.
# Formatting, lints (warnings are errors), then every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
    echo "cargo not found: install Rust ${RUST_VERSION:-1.95} (rustup or your distribution's package)" >&2
    exit 1
fi

echo "== headless rendering (Mesa lavapipe) and Chromium"
bash scripts/setup-headless.sh
# wgpu warns without a runtime dir; a private one per run keeps the log clean.
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
    XDG_RUNTIME_DIR=$(mktemp -d)
    chmod 0700 "$XDG_RUNTIME_DIR"
    export XDG_RUNTIME_DIR
fi
# No display: the tests must not depend on one.
unset DISPLAY WAYLAND_DISPLAY

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, warnings are errors)"
# The viewers alone first: built on their own, cargo gives spirit-core only the `clap` feature
# (no `cli`, no `train`), so this proves they compile without candle and the binary's crates,
# which the workspace build (features unified with spirit-tests') would not show.
cargo clippy -p spirit-console -p spirit-xr-bridge --all-targets --locked -- -D warnings
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== cargo test"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo test --workspace --locked 2>&1 | tee "$log"
# One closing line over every test binary (cargo prints one "test result" per binary).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "total: %d passed, %d failed\n", p, f }' "$log"
