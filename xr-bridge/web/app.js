// The reference XR client: connects to the bridge that served this page (same origin), draws
// the scene inline with orbit controls or in `immersive-ar` / `immersive-vr` where the browser
// offers them (select re-anchors the scene ahead of the wearer), shows
// telemetry and the camera, and plays a cue on every authority change. Read-only: it sends only
// its settings, its head pose and acknowledgements.

import { decodeServer, encodeHello, encodeView, encodeAck, inflateCompactCloud, Coding } from "./protocol.js";
import { Renderer, Orbit, mat4 } from "./render.js";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.hash.slice(1) || location.search.slice(1));
const token = params.get("token") ?? "";
const settings = {
  pointBudget: Number(params.get("budget") ?? 50000),
  maxCloudRateHz: Number(params.get("rate") ?? 30),
  cameraRateHz: Number(params.get("camera") ?? 5),
  name: params.get("name") ?? navigator.userAgent.slice(0, 60),
  // `#coding=1` asks for the 16-bit box coding only; by default the compact one first.
  cloudCodings: params.get("coding") === "1" ? [Coding.Box16] : [Coding.GridDelta, Coding.Box16],
};

// What the page knows; exposed for tests and debugging as `window.spirit`.
const state = {
  connected: false, hello: null, telemetry: null, poses: {}, ellipsoids: null,
  cloudPoints: 0, cloudTotal: 0, clouds: 0, cameraFrames: 0, camera: null, messages: 0, events: [], notices: [], degraded: null,
  lastError: null, close: null, cloudTimes: [], receivedMbps: 0, cloudCoding: null, codingFallbacks: 0,
};
window.spirit = state;
// Anything thrown outside a handler that catches it (an XR frame callback, say) is kept and
// shown, not lost in the console.
window.addEventListener("error", (e) => { state.lastError = `uncaught: ${e.message}`; });
window.addEventListener("unhandledrejection", (e) => { state.lastError = `unhandled: ${e.reason}`; });

const canvas = $("view");
// Without WebGL2 the page still shows telemetry, the camera and the cues.
let renderer = null;
try { renderer = new Renderer(canvas); } catch (err) { state.lastError = `3D view unavailable: ${err}`; }
const orbit = new Orbit(canvas);
let dirtyLines = true;

// --- audio cue: two tones, falling toward teleoperation, rising toward shared control ------
let audio = null;
$("sound").addEventListener("click", () => {
  audio = audio ?? new AudioContext();
  audio.resume();
  $("sound").textContent = "Sound is on";
});
function cue(toTeleop) {
  if (!audio) return;
  const tones = toTeleop ? [880, 523] : [523, 880];
  tones.forEach((f, i) => {
    const o = audio.createOscillator(), g = audio.createGain();
    o.frequency.value = f; o.connect(g); g.connect(audio.destination);
    const t0 = audio.currentTime + i * 0.14;
    g.gain.setValueAtTime(0.0001, t0); g.gain.exponentialRampToValueAtTime(0.25, t0 + 0.02);
    g.gain.exponentialRampToValueAtTime(0.0001, t0 + 0.13);
    o.start(t0); o.stop(t0 + 0.14);
  });
}

// --- telemetry panel ------------------------------------------------------------------------
const fmt = (v, digits = 4) => (v < 0 ? "–" : Number(v).toPrecision(digits));
function showTelemetry(t) {
  $("alpha").textContent = t.alpha.toFixed(2);
  const teleop = t.alpha > 0.75;
  $("authority").className = teleop ? "teleop" : "assist";
  $("authority-label").textContent = teleop ? "teleoperation" : "shared control";
  $("metric").textContent = fmt(t.metric);
  $("beta").textContent = fmt(t.beta);
  $("source").textContent = t.source;
  $("reason").textContent = t.reasonDetail || t.reason;
  $("reason").dataset.kind = t.reason;
  $("mode").textContent = t.mode;
  $("method").textContent = t.method || "–";
  $("estimate").textContent = t.estimateValid
    ? `valid, tr Σ ${fmt(t.estimateTrace)}, ${fmt(t.estimateLatencyMs, 3)} ms` : "invalid / none";
  $("refused").hidden = !t.refused;
  $("refused").textContent = t.refused ? `pedal refused: ${t.refused}` : "";
}
function logLine(text) {
  const li = document.createElement("li"); li.textContent = text;
  $("events").prepend(li);
  while ($("events").children.length > 30) $("events").lastChild.remove();
}

// --- connection -------------------------------------------------------------------------------
let socket = null;
function showCloud(m, decodeMs) {
  // Tests compare the decoded points with what was published.
  if (state.keepCloud) state.lastCloud = m;
  const t1 = performance.now();
  renderer?.setCloud(m);
  // [points, decode ms, upload ms, coding] of the last 100 clouds (the page benchmark reads them).
  state.cloudTimes.push([m.count, decodeMs, performance.now() - t1, m.coding ?? Coding.Box16]);
  if (state.cloudTimes.length > 100) state.cloudTimes.shift();
  state.cloudPoints = m.count; state.cloudTotal = m.totalPoints; state.clouds++;
  $("points").textContent = `${m.count} of ${m.totalPoints}`;
  if (state.clouds % 30 === 0 && socket?.readyState === WebSocket.OPEN) socket.send(encodeAck(m.seq));
}
const received = []; let receivedBytes = 0;
setInterval(() => {
  if (state.connected && socket?.readyState === WebSocket.OPEN) $("link").textContent = `connected, ${state.receivedMbps.toFixed(1)} Mbit/s, clouds in coding ${state.cloudCoding ?? "?"}`;
}, 1000);
let cameraUrl = null;
function connect() {
  // `robot=` picks one of the robots the bridge serves (its first without one).
  const robot = params.get("robot");
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token)}${robot ? `&robot=${encodeURIComponent(robot)}` : ""}`;
  socket = new WebSocket(url);
  socket.binaryType = "arraybuffer";
  socket.onopen = () => { state.connected = true; $("link").textContent = "connected"; socket.send(encodeHello(settings)); };
  socket.onclose = (e) => {
    state.connected = false; state.close = { code: e.code, reason: e.reason };
    $("link").textContent = `closed (${e.code}${e.reason ? ": " + e.reason : ""}); retrying`;
    setTimeout(connect, 2000);
  };
  socket.onmessage = (e) => {
    let m;
    const t0 = performance.now();
    // The achieved rate, as this page receives it (bytes over the last second).
    received.push([t0, e.data.byteLength]); receivedBytes += e.data.byteLength;
    while (received.length && t0 - received[0][0] > 1000) receivedBytes -= received.shift()[1];
    state.receivedMbps = (receivedBytes * 8) / 1e6;
    try { m = decodeServer(e.data); } catch (err) { state.lastError = String(err); $("link").textContent = `bad message: ${err}`; return; }
    const decodeMs = performance.now() - t0;
    state.messages++;
    switch (m.kind) {
      case "hello": state.hello = m; state.cloudCoding = m.cloudCoding; $("robot").textContent = m.robot; break;
      case "mesh": renderer?.setMesh(m.vertices, m.triangles); break;
      case "cloud": showCloud(m, decodeMs); break;
      case "compactCloud": {
        if (state.keepCloud) state.lastCompact = m;
        let c;
        try {
          // A test may set `window.spirit.inflateRaw` (a broken inflater) to try the fallback.
          c = state.inflateRaw ? inflateCompactCloud(m, state.inflateRaw) : inflateCompactCloud(m);
        } catch (err) {
          // A coding this page claimed but cannot decode here: say so and ask for coding 1.
          state.lastError = `compact cloud: ${err}`; state.codingFallbacks++;
          logLine(`could not decode a compact cloud (${err}); asking for the 16-bit coding`);
          settings.cloudCodings = [Coding.Box16];
          socket.send(encodeHello(settings));
          break;
        }
        showCloud(c, performance.now() - t0);
        break;
      }
      case "poses": state.poses = m.poses; dirtyLines = true; break;
      case "ellipsoids": state.ellipsoids = m; dirtyLines = true; break;
      case "telemetry": state.telemetry = m; showTelemetry(m); dirtyLines = true; break;
      case "event":
        state.events.push(m);
        logLine(`${new Date().toLocaleTimeString()} α ${m.oldAlpha.toFixed(2)} → ${m.newAlpha.toFixed(2)} (${m.source}: ${m.reasonDetail || m.reason})`);
        if (!m.refusal && m.newAlpha !== m.oldAlpha) cue(m.newAlpha > m.oldAlpha);
        break;
      case "camera": {
        if (cameraUrl) URL.revokeObjectURL(cameraUrl);
        cameraUrl = URL.createObjectURL(new Blob([m.jpeg], { type: "image/jpeg" }));
        $("camera").src = cameraUrl; $("camera-panel").hidden = false;
        $("camera-name").textContent = `${m.name} ${m.width}×${m.height}`;
        state.cameraFrames++; state.camera = { name: m.name, width: m.width, height: m.height };
        break;
      }
      case "degraded": state.degraded = m; logLine(`degraded: ${m.reason} (${m.pointBudget} points, ${m.cloudRateHz} Hz)`); break;
      case "notice": state.notices.push(m); logLine(`${m.level}: ${m.text}`); break;
    }
  };
}
connect();

// --- inline rendering -------------------------------------------------------------------------
function resize() {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.floor(canvas.clientWidth * dpr), h = Math.floor(canvas.clientHeight * dpr);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
}
function inlineFrame() {
  if (xrSession || !renderer) return;
  if (state.xr) state.xr.inlineFrames++;
  resize();
  if (dirtyLines) { renderer.setLines(state.poses, state.ellipsoids, state.telemetry); dirtyLines = false; }
  renderer.gl.bindFramebuffer(renderer.gl.FRAMEBUFFER, null);
  renderer.gl.viewport(0, 0, canvas.width, canvas.height);
  renderer.draw(orbit.viewProj(canvas.width / Math.max(canvas.height, 1)));
  requestAnimationFrame(inlineFrame);
}
requestAnimationFrame(inlineFrame);

// --- immersive sessions (HoloLens 2: immersive-ar; Quest: immersive-ar or immersive-vr) -------
// The robot's world is z-up; WebXR's is y-up. The scene is placed at 1:1 scale with the robot's
// world origin 2 m in front of the wearer and 1 m below the head, facing the way the head faces
// (yaw only), when the session starts and again on every select (a controller's trigger, a hand
// pinch, HoloLens' air tap): "re-anchor here".
const worldToXrAxes = [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1]; // z-up → y-up
const aheadOfHead = mat4.mul([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -1.0, -2.0, 1], worldToXrAxes);
let xrFromWorld = aheadOfHead, worldFromXr = rigidInverse(aheadOfHead);
let xrSession = null, xrSpace = null, lastViewSent = 0, anchorPending = false;
// What the immersive path did, for tests (`window.spirit.xr`).
state.xr = { mode: null, frames: 0, anchors: 0, anchorInXr: null, headInXr: null, headInWorld: null, views: 0, sessions: 0, ended: 0, inlineFrames: 0, measure: false, frameMs: [] };

/// The inverse of a rigid column-major 4×4 [R t; 0 1]: [Rᵀ −Rᵀt; 0 1].
function rigidInverse(m) {
  const o = [m[0], m[4], m[8], 0, m[1], m[5], m[9], 0, m[2], m[6], m[10], 0, 0, 0, 0, 1];
  for (let r = 0; r < 3; r++) o[12 + r] = -(o[r] * m[12] + o[4 + r] * m[13] + o[8 + r] * m[14]);
  return o;
}
/// The unit quaternion [x, y, z, w] of a column-major rotation (Shepperd's method).
function matToQuat(m) {
  const [m00, m10, m20, m01, m11, m21, m02, m12, m22] = [m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]];
  const tr = m00 + m11 + m22;
  let q;
  if (tr > 0) { const s = Math.sqrt(tr + 1) * 2; q = [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, s / 4]; }
  else if (m00 > m11 && m00 > m22) { const s = Math.sqrt(1 + m00 - m11 - m22) * 2; q = [s / 4, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]; }
  else if (m11 > m22) { const s = Math.sqrt(1 + m11 - m00 - m22) * 2; q = [(m01 + m10) / s, s / 4, (m12 + m21) / s, (m02 - m20) / s]; }
  else { const s = Math.sqrt(1 + m22 - m00 - m11) * 2; q = [(m02 + m20) / s, (m12 + m21) / s, s / 4, (m10 - m01) / s]; }
  return q;
}
/// Places the scene ahead of the head pose `xrFromHead` (column-major), turned by its yaw.
function anchorAhead(xrFromHead) {
  const h = xrFromHead, fx = -h[8], fz = -h[10]; // the head's forward (−z) in XR
  const yaw = Math.hypot(fx, fz) > 1e-6 ? Math.atan2(-fx, -fz) : 0;
  const c = Math.cos(yaw), s = Math.sin(yaw);
  const headYaw = [c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, h[12], h[13], h[14], 1];
  xrFromWorld = mat4.mul(headYaw, aheadOfHead);
  worldFromXr = rigidInverse(xrFromWorld);
  state.xr.anchors++;
  state.xr.anchorInXr = [xrFromWorld[12], xrFromWorld[13], xrFromWorld[14]];
}

async function enterXr(mode) {
  const session = await navigator.xr.requestSession(mode, { optionalFeatures: ["local-floor"] });
  xrSession = session;
  await renderer.gl.makeXRCompatible();
  session.updateRenderState({ baseLayer: new XRWebGLLayer(session, renderer.gl) });
  xrSpace = await session.requestReferenceSpace("local-floor").catch(() => session.requestReferenceSpace("local"));
  Object.assign(state.xr, { mode, frames: 0, sessions: state.xr.sessions + 1 });
  anchorPending = true;
  session.addEventListener("select", () => { anchorPending = true; logLine("re-anchored the scene ahead of you"); });
  session.addEventListener("end", () => {
    xrSession = null; state.xr.ended++; state.xr.mode = null;
    requestAnimationFrame(inlineFrame);
  });
  session.requestAnimationFrame(xrFrame);
}
async function setupXr() {
  if (!renderer || !navigator.xr) return;
  for (const [mode, id] of [["immersive-ar", "enter-ar"], ["immersive-vr", "enter-vr"]]) {
    if (!(await navigator.xr.isSessionSupported(mode).catch(() => false))) continue;
    $(id).hidden = false;
    $(id).addEventListener("click", () => enterXr(mode).catch((err) => { state.lastError = `${mode}: ${err}`; }));
  }
}
function xrFrame(time, frame) {
  const started = performance.now();
  const session = frame.session;
  session.requestAnimationFrame(xrFrame);
  const pose = frame.getViewerPose(xrSpace);
  if (!pose) return;
  const xrFromHead = Array.from(pose.transform.matrix);
  if (anchorPending) { anchorAhead(xrFromHead); anchorPending = false; }
  state.xr.frames++;
  if (dirtyLines) { renderer.setLines(state.poses, state.ellipsoids, state.telemetry); dirtyLines = false; }
  const layer = session.renderState.baseLayer, gl = renderer.gl;
  const ar = state.xr.mode === "immersive-ar";
  gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
  // AR: transparent where nothing is drawn (see-through); VR: the inline view's background.
  if (ar) gl.clearColor(0, 0, 0, 0); else gl.clearColor(0.09, 0.1, 0.12, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  for (const view of pose.views) {
    const vp = layer.getViewport(view);
    gl.viewport(vp.x, vp.y, vp.width, vp.height);
    const viewProj = mat4.mul(mat4.mul(Array.from(view.projectionMatrix), Array.from(view.transform.inverse.matrix)), xrFromWorld);
    renderer.draw(viewProj, { clear: false, meshAlpha: ar ? 0.35 : 1 });
  }
  // The page benchmark sets `measure`: the frame's whole cost, GPU (software here) included.
  if (state.xr.measure) {
    gl.finish();
    state.xr.frameMs.push(performance.now() - started);
    if (state.xr.frameMs.length > 1000) state.xr.frameMs.shift();
  }
  // Head pose in the robot's world at 10 Hz (for the supervisor's view; never a command).
  const worldFromHead = mat4.mul(worldFromXr, xrFromHead);
  state.xr.headInXr = [xrFromHead[12], xrFromHead[13], xrFromHead[14]];
  state.xr.headInWorld = [worldFromHead[12], worldFromHead[13], worldFromHead[14]];
  if (socket?.readyState === WebSocket.OPEN && time - lastViewSent > 100) {
    lastViewSent = time;
    socket.send(encodeView(state.xr.headInWorld, matToQuat(worldFromHead)));
    state.xr.views++;
  }
}
setupXr();
