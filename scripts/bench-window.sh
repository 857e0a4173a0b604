#!/usr/bin/env bash
# The console's windowed benchmark (issue #14's figures): the real `spirit-console --demo` in an
# Xvfb window for SECONDS, then its report — the console's frame rate and CPU, and the embedded
# system's summary (sensor rate, estimate age, stale-estimate fail-safes, switches, flicker,
# detection and recovery per injected failure).
#
#   scripts/bench-window.sh [SECONDS=600] [--scenario nominal|failures] [--backend vulkan|gl]
#                           [--beside-build] [--out DIR] [-- extra console flags]
#
# --beside-build compiles spirit-core from scratch (release, its own target folder) beside the
# run, as a developer's laptop would. Needs Xvfb and a release build of spirit-console
# (`cargo build --release --bin spirit-console`). Writes DIR/report.json and DIR/screen.png.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=600
scenario=failures
backend=auto
beside=0
out=""
extra=()
while [ $# -gt 0 ]; do
    case "$1" in
        --scenario) scenario="$2"; shift 2 ;;
        --backend) backend="$2"; shift 2 ;;
        --beside-build) beside=1; shift ;;
        --out) out="$2"; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        *) seconds="$1"; shift ;;
    esac
done
out=${out:-$(mktemp -d)}
mkdir -p "$out"
bin=target/release/spirit-console
[ -x "$bin" ] || { echo "bench-window: build it first: cargo build --release --bin spirit-console" >&2; exit 1; }
command -v Xvfb >/dev/null || { echo "bench-window: Xvfb missing (scripts/setup-headless.sh)" >&2; exit 1; }

# Xvfb picks a free display itself (-displayfd) and writes its number once it accepts clients.
Xvfb -displayfd 1 -screen 0 1600x900x24 -nolisten tcp >"$out/xvfb.display" 2>/dev/null &
xvfb=$!
builder=""
cleanup() {
    kill "$xvfb" 2>/dev/null || true
    [ -n "$builder" ] && kill -- -"$builder" 2>/dev/null || true
    rm -rf "$out/beside-target"
}
trap cleanup EXIT
for _ in $(seq 100); do [ -s "$out/xvfb.display" ] && break; sleep 0.1; done
[ -s "$out/xvfb.display" ] || { echo "bench-window: Xvfb reported no display within 10 s" >&2; exit 1; }
display=":$(tr -d '[:space:]' <"$out/xvfb.display")"
if [ "$beside" = 1 ]; then
    set -m
    (cargo build --release --locked -p spirit-core --target-dir "$out/beside-target" >/dev/null 2>&1) &
    builder=$!
    set +m
fi
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
chmod 0700 "$XDG_RUNTIME_DIR"
( sleep $((seconds > 30 ? seconds - 10 : seconds / 2)); import -display "$display" -window root "$out/screen.png" ) &
shot=$!
DISPLAY=$display HOME="$out" XDG_DATA_HOME="$out/data" RUST_LOG=warn \
    "$bin" --demo --scenario "$scenario" --backend "$backend" --quit-after "$seconds" \
    --report "$out/report.json" "${extra[@]}"
# The screenshot only: a bare `wait` would also wait for Xvfb, which runs until the trap.
wait "$shot" || true
python3 - "$out/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
c, d = r["console"], r["demo"]
print(json.dumps({
    "adapter": c["adapter"], "point_path": c["point_path"],
    "console_fps": round(c["mean_fps"] or 0, 1), "console_cpu_cores": round(c["cpu_cores"] or 0, 3),
    "wgpu_errors": c["wgpu_errors"],
    "sensor_hz": round(d.get("sensor_rate_hz") or 0, 2),
    "estimate_age_ms": d.get("estimate_age_ms"),
    "stale_estimate_failsafes": d.get("stale_estimate_failsafes"),
    "alpha_switches_per_min": round(d.get("alpha_switches_per_min", 0), 2),
    "flicker_switches": d.get("flicker_switches"),
    "unexplained_flicker": d.get("unexplained_flicker"),
    "flicker_by_cause": d.get("flicker_by_cause"),
    "perception_ms": {k: (d.get("perception") or {}).get(k) for k in ("capture_ms", "queued_ms", "compute_ms")},
    "failures": [d.get("failures_injected"), d.get("failures_detected")],
    "detection_latency_ms": d.get("detection_latency_ms"),
    "detection_bound_ms": d.get("detection_bound_ms"),
    "detection_bound_dead_sensor_ms": d.get("detection_bound_dead_sensor_ms"),
    "recovery_ms": d.get("recovery_ms"),
    "false_teleop_switches": d.get("false_teleop_switches"),
    "explained": d.get("explained_teleop_switches"),
    "assist_fraction": round(d.get("assist_fraction", 0), 3),
    "loop_jitter_us": d.get("loop_jitter_us"),
    # Recoveries slower than dwell + ramp + one frame, with what held guidance off after the
    # window (beyond the dwell and the ramp themselves).
    "slow_recoveries": [
        {"onset_s": round(x["onset_s"], 1), "kind": x["kind"],
         "recovered_after_ms": round(x["recovered_after_ms"]),
         "held_after_ms": {k: round(v) for k, v in (x.get("held_after_ms") or {}).items()}}
        for x in d.get("detections", [])
        if (x.get("recovered_after_ms") or 0) > 550
    ],
}, indent=1))
PY
echo "report: $out/report.json  screenshot: $out/screen.png"
