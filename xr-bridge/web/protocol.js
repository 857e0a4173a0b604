// The XR protocol, version 1, in the browser (xr-bridge/PROTOCOL.md; the Rust side is
// xr-bridge/src/protocol/). Little-endian; a 16-byte header on every message.

import { inflateSync } from "./vendor/fflate.js";

export const VERSION = 1;
export const HEADER_LEN = 16;

export const Kind = Object.freeze({
  Hello: 0x01, Mesh: 0x02, Cloud: 0x03, Poses: 0x04, Telemetry: 0x05, Event: 0x06,
  Camera: 0x07, Degraded: 0x08, Notice: 0x09, Ellipsoids: 0x0a, CompactCloud: 0x0b,
  ClientHello: 0x81, View: 0x82, Gesture: 0x83, Ack: 0x84,
});

/// Cloud codings (PROTOCOL.md, "Cloud codings"): 1 = 16-bit box (Cloud), 2 = grid-delta-deflate
/// (CompactCloud), inflated with fflate's synchronous raw-DEFLATE decoder (`vendor/`).
export const Coding = Object.freeze({ Box16: 1, GridDelta: 2 });
/// The most points a compact cloud may claim (the protocol's largest budget).
const MAX_COMPACT_POINTS = 1000000;
let scratch = new Uint8Array(0);
/// The largest grid cell magnitude (2^23 − 1).
const MAX_CELL = 8388607;

export const PoseId = Object.freeze({
  1: "tool", 2: "fixture_target", 3: "base", 4: "sensor", 5: "perceived_partition", 6: "hand",
});
export const Source = Object.freeze({ 0: "unspecified", 1: "uncertainty", 2: "pedal", 3: "failsafe" });
export const Mode = Object.freeze({
  0: "none", 1: "grasp_valve", 2: "turn_valve", 3: "pick_cage", 4: "place_cage",
});

const utf8 = new TextDecoder("utf-8", { fatal: true });

class Reader {
  constructor(buffer) { this.view = new DataView(buffer); this.buffer = buffer; this.off = 0; }
  need(n, field) {
    if (this.off + n > this.view.byteLength) throw new Error(`message ends inside ${field}`);
  }
  u8(f) { this.need(1, f); return this.view.getUint8(this.off++); }
  u16(f) { this.need(2, f); const v = this.view.getUint16(this.off, true); this.off += 2; return v; }
  u32(f) { this.need(4, f); const v = this.view.getUint32(this.off, true); this.off += 4; return v; }
  i64(f) { this.need(8, f); const v = this.view.getBigInt64(this.off, true); this.off += 8; return v; }
  f32(f) { this.need(4, f); const v = this.view.getFloat32(this.off, true); this.off += 4; return v; }
  vec3(f) { return [this.f32(f), this.f32(f), this.f32(f)]; }
  quat(f) { return [this.f32(f), this.f32(f), this.f32(f), this.f32(f)]; }
  pose(f) { return { position: this.vec3(f), rotation: this.quat(f) }; }
  string(f) {
    const n = this.u16(f); this.need(n, f);
    const s = utf8.decode(new Uint8Array(this.buffer, this.off, n)); this.off += n; return s;
  }
}

/// Decodes one server message (an ArrayBuffer) into a plain object with a `kind` name.
export function decodeServer(buffer) {
  const r = new Reader(buffer);
  const version = r.u8("version");
  if (version !== VERSION) throw new Error(`protocol version ${version}, this page speaks ${VERSION}`);
  const kind = r.u8("kind");
  r.u16("flags");
  const seq = r.u32("seq");
  const stampNs = r.i64("stamp");
  const head = { seq, stampNs };
  switch (kind) {
    case Kind.Hello:
      return { ...head, kind: "hello", robot: r.string("robot"), bridgeVersion: r.string("bridge"),
        pointBudget: r.u32("budget"), cloudRateHz: r.f32("rate"), cameraRateHz: r.f32("camera"),
        // Absent from bridges before codings existed: coding 1.
        cloudCoding: r.off < buffer.byteLength ? r.u8("coding") : Coding.Box16 };
    case Kind.Mesh: {
      const id = r.u8("id"); r.u8("reserved");
      const name = r.string("name");
      const nv = r.u32("vertices"), nt = r.u32("triangles");
      r.need(nv * 12 + nt * 12, "mesh arrays");
      const vertices = new Float32Array(buffer.slice(r.off, r.off + nv * 12)); r.off += nv * 12;
      const triangles = new Uint32Array(buffer.slice(r.off, r.off + nt * 12)); r.off += nt * 12;
      return { ...head, kind: "mesh", id, name, vertices, triangles };
    }
    case Kind.Cloud: {
      const id = r.u8("id"), flags = r.u8("flags"); r.u16("reserved");
      const worldFromCloud = r.pose("pose");
      const min = r.vec3("min"), extent = r.vec3("extent");
      const totalPoints = r.u32("total"), count = r.u32("count");
      const colour = (flags & 1) === 1;
      r.need(count * (colour ? 8 : 6), "points");
      const positions = new Uint16Array(buffer, r.off, count * 3); r.off += count * 6;
      let colours = null;
      if (colour) { colours = new Uint16Array(buffer, r.off, count); r.off += count * 2; }
      return { ...head, kind: "cloud", id, worldFromCloud, min, extent, totalPoints, count,
        positions, colours };
    }
    case Kind.CompactCloud: {
      const id = r.u8("id"), flags = r.u8("flags"), coding = r.u8("coding"); r.u8("reserved");
      if (coding !== Coding.GridDelta) throw new Error(`compact cloud in coding ${coding}, this page decodes 2`);
      const worldFromCloud = r.pose("pose");
      const resolution = r.f32("resolution");
      const totalPoints = r.u32("total"), count = r.u32("count"), packedLen = r.u32("packed length");
      r.need(packedLen, "packed points");
      const packed = new Uint8Array(buffer, r.off, packedLen); r.off += packedLen;
      return { ...head, kind: "compactCloud", id, worldFromCloud, resolution, totalPoints, count,
        colour: (flags & 1) === 1, alongRays: (flags & 2) === 2, packed };
    }
    case Kind.Poses: {
      const n = r.u8("count"); const poses = {};
      for (let i = 0; i < n; i++) { const id = r.u8("id"); poses[PoseId[id] ?? `pose${id}`] = r.pose("pose"); }
      return { ...head, kind: "poses", poses };
    }
    case Kind.Telemetry: {
      const t = { alpha: r.f32("alpha"), metric: r.f32("metric"), beta: r.f32("beta"),
        estimateTrace: r.f32("trace"), estimateLatencyMs: r.f32("latency") };
      t.source = Source[r.u8("source")] ?? "unspecified";
      t.mode = Mode[r.u8("mode")] ?? "none";
      t.estimateValid = r.u8("valid") !== 0; r.u8("reserved");
      t.reason = r.string("reason"); t.reasonDetail = r.string("detail");
      t.refused = r.string("refused"); t.method = r.string("method");
      return { ...head, kind: "telemetry", ...t };
    }
    case Kind.Event:
      return { ...head, kind: "event", oldAlpha: r.f32("old"), newAlpha: r.f32("new"),
        source: Source[r.u8("source")] ?? "unspecified", refusal: r.u8("refusal") !== 0,
        reason: r.string("reason"), reasonDetail: r.string("detail") };
    case Kind.Camera: {
      const name = r.string("name"); const width = r.u16("w"), height = r.u16("h");
      const n = r.u32("len"); r.need(n, "jpeg");
      const jpeg = new Uint8Array(buffer, r.off, n); r.off += n;
      return { ...head, kind: "camera", name, width, height, jpeg };
    }
    case Kind.Degraded:
      return { ...head, kind: "degraded", cloudRateHz: r.f32("rate"), pointBudget: r.u32("budget"),
        reason: r.string("reason") };
    case Kind.Notice:
      return { ...head, kind: "notice", level: r.u8("level") === 1 ? "warning" : "info", text: r.string("text") };
    case Kind.Ellipsoids: {
      const kSigma = r.f32("k"); const n = r.u8("count"); const items = [];
      for (let i = 0; i < n; i++) {
        items.push({ id: r.u8("id"), center: r.vec3("center"), rotation: r.quat("rotation"), radii: r.vec3("radii") });
      }
      return { ...head, kind: "ellipsoids", kSigma, items };
    }
    default:
      // A later minor addition: ignored (PROTOCOL.md, "Versioning").
      return { ...head, kind: "unknown", code: kind };
  }
}

/// Inflates a compact cloud's points (coding 2) into the form `Cloud` messages decode to, with
/// positions as metres in the cloud frame (`points`, Float32Array x, y, z) instead of 16-bit
/// box steps. Throws (names what was wrong) on anything but exactly `count` points.
/// `inflateRaw` is fflate's unless given (tests pass a broken one).
export function inflateCompactCloud(m, inflateRaw = (bytes, out) => inflateSync(bytes, { out })) {
  if (m.count > MAX_COMPACT_POINTS) throw new Error(`compact cloud of ${m.count} points (at most ${MAX_COMPACT_POINTS})`);
  // At most 15 bytes a point (PROTOCOL.md); a stream that fills the buffer is refused. The
  // buffer is reused from cloud to cloud (the planes are read before this returns).
  const limit = Math.max(1, 15 * m.count) + 1;
  if (scratch.length < limit) scratch = new Uint8Array(limit);
  const planes = inflateRaw(m.packed, scratch.subarray(0, limit));
  if (planes.length >= limit) throw new Error(`compact cloud inflates past ${limit - 1} bytes`);
  const n = m.count, res = m.resolution, rays = m.alongRays, end = planes.length;
  const points = new Float32Array(3 * n), depth = new Int32Array(n);
  let at = 0;
  // Varints inlined (zig-zag LEB128, at most 4 bytes): this loop is the decode's cost.
  // Depth first (the x and y predictions need it), then x and y: the previous point's value,
  // or its ray scaled to the new depth (PROTOCOL.md; integers below 2^48 are exact here).
  let previous = 0;
  for (let i = 0; i < n; i++) {
    let b = planes[at++], v = b & 0x7f;
    if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 7;
      if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 14;
        if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 21;
          if (b > 0x7f) throw new Error("compact cloud: a difference longer than 4 bytes"); } } }
    previous += (v >>> 1) ^ -(v & 1);
    if (previous > MAX_CELL || previous < -MAX_CELL) throw new Error(`compact cloud: cell ${previous} is off the grid`);
    depth[i] = previous; points[3 * i + 2] = previous * res;
  }
  for (let axis = 0; axis < 2; axis++) {
    let p = 0, zp = 0;
    for (let i = 0, k = axis; i < n; i++, k += 3) {
      let b = planes[at++], v = b & 0x7f;
      if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 7;
        if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 14;
          if (b > 0x7f) { b = planes[at++]; v |= (b & 0x7f) << 21;
            if (b > 0x7f) throw new Error("compact cloud: a difference longer than 4 bytes"); } } }
      const z = depth[i];
      const predicted = rays && zp >= 64 && 2 * z >= zp && z <= 2 * zp
        ? Math.floor((2 * p * z + zp) / (2 * zp)) : p;
      p = predicted + ((v >>> 1) ^ -(v & 1)); zp = z;
      if (p > MAX_CELL || p < -MAX_CELL) throw new Error(`compact cloud: cell ${p} is off the grid`);
      points[k] = p * res;
    }
  }
  if (at > end) throw new Error("compact cloud: the position planes end early");
  let colours = null;
  if (m.colour) {
    if (at + 3 * n > planes.length) throw new Error("compact cloud: the colour planes end early");
    colours = new Uint16Array(n);
    for (const [shift, mask] of [[11, 0x1f], [5, 0x3f], [0, 0x1f]]) {
      let v = 0;
      for (let i = 0; i < n; i++) { v = (v + planes[at++]) & mask; colours[i] |= v << shift; }
    }
  }
  if (at !== planes.length) throw new Error(`compact cloud: ${planes.length - at} bytes after ${n} points`);
  return { seq: m.seq, stampNs: m.stampNs, kind: "cloud", id: m.id, worldFromCloud: m.worldFromCloud,
    totalPoints: m.totalPoints, count: n, points, colours, coding: Coding.GridDelta };
}

class Writer {
  constructor() { this.bytes = []; }
  u8(v) { this.bytes.push(v & 0xff); }
  u16(v) { this.u8(v); this.u8(v >> 8); }
  u32(v) { const b = new Uint8Array(new Uint32Array([v >>> 0]).buffer); this.bytes.push(...b); }
  f32(v) { const b = new Uint8Array(new Float32Array([v]).buffer); this.bytes.push(...b); }
  i64(v) { const b = new Uint8Array(new BigInt64Array([BigInt(v)]).buffer); this.bytes.push(...b); }
  string(s) { const b = new TextEncoder().encode(s).slice(0, 64); this.u16(b.length); this.bytes.push(...b); }
  header(kind, seq) { this.u8(VERSION); this.u8(kind); this.u16(0); this.u32(seq); this.i64(BigInt(Date.now()) * 1000000n); }
  done() { return new Uint8Array(this.bytes).buffer; }
}

let clientSeq = 0;

/// `cloudCodings`: the codings this page decodes, preferred first.
export function encodeHello({ pointBudget, maxCloudRateHz, cameraRateHz, name, cloudCodings }) {
  const w = new Writer(); w.header(Kind.ClientHello, ++clientSeq);
  w.u32(pointBudget); w.f32(maxCloudRateHz); w.f32(cameraRateHz); w.string(name);
  const codings = cloudCodings ?? [Coding.Box16];
  w.u8(codings.length); codings.forEach((c) => w.u8(c));
  return w.done();
}

/// `worldFromHead` in the robot's world frame (z up): position [x, y, z], rotation [x, y, z, w].
export function encodeView(position, rotation) {
  const w = new Writer(); w.header(Kind.View, ++clientSeq);
  position.forEach((v) => w.f32(v)); rotation.forEach((v) => w.f32(v)); return w.done();
}

export function encodeAck(seq) {
  const w = new Writer(); w.header(Kind.Ack, ++clientSeq); w.u32(seq); return w.done();
}

/// RGB565 → [r, g, b] in 0..1.
export function rgb565(c) {
  return [((c >> 11) & 0x1f) / 31, ((c >> 5) & 0x3f) / 63, (c & 0x1f) / 31];
}
