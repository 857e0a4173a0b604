// A small WebGL2 renderer for the XR client: the twin mesh, the live cloud, pose axes and the
// covariance glyphs. World frame is the robot's (z up, metres). No dependencies.


const VS = `#version 300 es
uniform mat4 u_mvp; uniform float u_size;
in vec3 a_pos; in vec3 a_col; out vec3 v_col;
void main() { gl_Position = u_mvp * vec4(a_pos, 1.0); gl_PointSize = u_size; v_col = a_col; }`;
const FS = `#version 300 es
precision mediump float; in vec3 v_col; out vec4 o; uniform float u_alpha;
void main() { o = vec4(v_col, u_alpha); }`;

export const ASSIST = [0.2, 0.75, 0.45];
export const TELEOP = [0.95, 0.55, 0.15];

// --- 4×4 column-major matrices ------------------------------------------------------------
export const mat4 = {
  identity: () => [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
  mul(a, b) {
    const o = new Array(16).fill(0);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
      let s = 0; for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k]; o[c * 4 + r] = s;
    }
    return o;
  },
  perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
    return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0];
  },
  lookAt(eye, target, up) {
    const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    const norm = (v) => { const l = Math.hypot(...v) || 1; return v.map((x) => x / l); };
    const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    const z = norm(sub(eye, target)), x = norm(cross(up, z)), y = cross(z, x);
    return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
  },
};

/// Rotates v by unit quaternion q = [x, y, z, w].
export function rotate(q, v) {
  const [x, y, z, w] = q;
  const tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
}

function compile(gl) {
  const sh = (type, src) => {
    const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  };
  const p = gl.createProgram();
  gl.attachShader(p, sh(gl.VERTEX_SHADER, VS)); gl.attachShader(p, sh(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  return p;
}

class Layer {
  constructor(gl) { this.gl = gl; this.pos = gl.createBuffer(); this.col = gl.createBuffer(); this.count = 0; this.index = null; this.indexCount = 0; }
  set(positions, colours, indices) {
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.pos); gl.bufferData(gl.ARRAY_BUFFER, positions, gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.col); gl.bufferData(gl.ARRAY_BUFFER, colours, gl.DYNAMIC_DRAW);
    this.count = positions.length / 3;
    if (indices) {
      this.index = this.index ?? gl.createBuffer();
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.index);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, indices, gl.STATIC_DRAW);
      this.indexCount = indices.length;
    }
  }
}

export class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: true, xrCompatible: true, preserveDrawingBuffer: true });
    if (!gl) throw new Error("WebGL2 is not available in this browser");
    this.gl = gl; this.canvas = canvas;
    this.program = compile(gl);
    this.loc = {
      mvp: gl.getUniformLocation(this.program, "u_mvp"), size: gl.getUniformLocation(this.program, "u_size"),
      alpha: gl.getUniformLocation(this.program, "u_alpha"),
      pos: gl.getAttribLocation(this.program, "a_pos"), col: gl.getAttribLocation(this.program, "a_col"),
    };
    this.mesh = new Layer(gl); this.cloud = new Layer(gl); this.lines = new Layer(gl);
    this.pointSize = 2.0;
  }

  setMesh(vertices, triangles) {
    // Shade per vertex by a fixed light on the averaged normals: enough to read the shapes.
    const n = vertices.length / 3, normals = new Float32Array(vertices.length);
    for (let t = 0; t < triangles.length; t += 3) {
      const [a, b, c] = [triangles[t], triangles[t + 1], triangles[t + 2]];
      const v = (i) => [vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]];
      const [pa, pb, pc] = [v(a), v(b), v(c)];
      const u = [pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]], w = [pc[0] - pa[0], pc[1] - pa[1], pc[2] - pa[2]];
      const nn = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
      for (const i of [a, b, c]) for (let k = 0; k < 3; k++) normals[3 * i + k] += nn[k];
    }
    const colours = new Float32Array(vertices.length);
    const light = [0.4, -0.5, 0.77];
    for (let i = 0; i < n; i++) {
      const nv = [normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]];
      const l = Math.hypot(...nv) || 1;
      const d = Math.abs((nv[0] * light[0] + nv[1] * light[1] + nv[2] * light[2]) / l);
      const g = 0.35 + 0.45 * d;
      colours.set([g * 0.85, g * 0.88, g], 3 * i);
    }
    this.mesh.set(vertices, colours, triangles);
  }

  /// A decoded cloud message → world-frame points (dequantised, placed, coloured).
  setCloud(m) {
    // Dequantise and move into the world in one allocation-free pass (a 50k-point cloud every
    // frame period: per-point arrays cost ~10 ms here, this loop ~1 ms).
    const n = m.count, out = new Float32Array(3 * n), col = new Float32Array(3 * n);
    const [qx, qy, qz, qw] = m.worldFromCloud.rotation, [tx, ty, tz] = m.worldFromCloud.position;
    // Coding 1 carries 16-bit box steps (min + q · extent / 65535), coding 2 metres already.
    const boxed = !m.points;
    const sx = boxed ? m.extent[0] / 65535 : 1, sy = boxed ? m.extent[1] / 65535 : 1, sz = boxed ? m.extent[2] / 65535 : 1;
    const [mx, my, mz] = boxed ? m.min : [0, 0, 0], pos = boxed ? m.positions : m.points;
    let zmin = Infinity, zmax = -Infinity;
    for (let i = 0, k = 0; i < n; i++, k += 3) {
      const px = mx + pos[k] * sx, py = my + pos[k + 1] * sy, pz = mz + pos[k + 2] * sz;
      // v' = v + w·t + q×t with t = 2 q×v (the rotation `rotate` does, inlined).
      const cx = 2 * (qy * pz - qz * py), cy = 2 * (qz * px - qx * pz), cz = 2 * (qx * py - qy * px);
      const wx = px + qw * cx + (qy * cz - qz * cy) + tx;
      const wy = py + qw * cy + (qz * cx - qx * cz) + ty;
      const wz = pz + qw * cz + (qx * cy - qy * cx) + tz;
      out[k] = wx; out[k + 1] = wy; out[k + 2] = wz;
      if (wz < zmin) zmin = wz;
      if (wz > zmax) zmax = wz;
    }
    const colours = m.colours, span = Math.max(zmax - zmin, 1e-6);
    for (let i = 0, k = 0; i < n; i++, k += 3) {
      if (colours) {
        const c = colours[i];
        col[k] = ((c >> 11) & 0x1f) / 31; col[k + 1] = ((c >> 5) & 0x3f) / 63; col[k + 2] = (c & 0x1f) / 31;
        continue;
      }
      const s = (out[k + 2] - zmin) / span;
      col[k] = 0.25 + 0.7 * s; col[k + 1] = 0.55 + 0.35 * (1 - Math.abs(2 * s - 1)); col[k + 2] = 1.0 - 0.7 * s;
    }
    this.cloud.set(out, col);
  }

  /// Line segments: poses as RGB axes, ellipsoids as their three principal rings, and an
  /// authority bar above the scene (length ∝ tr Σ / β, colour by α).
  setLines(poses, ellipsoids, telemetry) {
    const p = [], c = [];
    const seg = (a, b, col) => { p.push(...a, ...b); c.push(...col, ...col); };
    const axes = (pose, len) => {
      const o = pose.position;
      [[1, 0, 0], [0, 1, 0], [0, 0, 1]].forEach((e, i) => {
        const d = rotate(pose.rotation, e);
        seg(o, [o[0] + d[0] * len, o[1] + d[1] * len, o[2] + d[2] * len], [[0.9, 0.2, 0.2], [0.2, 0.85, 0.3], [0.25, 0.45, 1.0]][i]);
      });
    };
    const teleop = telemetry ? telemetry.alpha > 0.75 : true;
    const glyph = teleop ? TELEOP : ASSIST;
    for (const [name, pose] of Object.entries(poses ?? {})) {
      axes(pose, name === "perceived_partition" ? 0.22 : name === "sensor" ? 0.09 : 0.15);
    }
    for (const e of ellipsoids?.items ?? []) {
      const ax = [[1, 0, 0], [0, 1, 0], [0, 0, 1]].map((v, i) => rotate(e.rotation, v).map((x) => x * e.radii[i]));
      for (const [a, b] of [[0, 1], [1, 2], [0, 2]]) {
        if (e.radii[a] === 0 && e.radii[b] === 0) continue;
        const N = 40;
        for (let k = 0; k < N; k++) {
          const pt = (j) => {
            const th = (2 * Math.PI * j) / N;
            return [0, 1, 2].map((d) => e.center[d] + ax[a][d] * Math.cos(th) + ax[b][d] * Math.sin(th));
          };
          seg(pt(k), pt(k + 1), glyph);
        }
      }
    }
    if (telemetry) {
      const ratio = telemetry.beta > 0 && telemetry.metric >= 0 ? Math.min(telemetry.metric / telemetry.beta, 2) : 2;
      const y0 = -1.2, z = 2.4, x0 = -1.0;
      seg([x0, y0, z], [x0 + 2.0, y0, z], [0.4, 0.4, 0.45]);
      seg([x0 + 1.0, y0, z - 0.05], [x0 + 1.0, y0, z + 0.05], [0.9, 0.9, 0.9]);
      for (let k = 0; k < 5; k++) seg([x0, y0, z + 0.01 * k], [x0 + ratio, y0, z + 0.01 * k], glyph);
    }
    this.lines.set(new Float32Array(p), new Float32Array(c));
  }

  drawLayer(layer, mode, mvp, size, alpha) {
    const gl = this.gl;
    if (layer.count === 0) return;
    gl.uniformMatrix4fv(this.loc.mvp, false, mvp);
    gl.uniform1f(this.loc.size, size); gl.uniform1f(this.loc.alpha, alpha);
    gl.bindBuffer(gl.ARRAY_BUFFER, layer.pos); gl.enableVertexAttribArray(this.loc.pos);
    gl.vertexAttribPointer(this.loc.pos, 3, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ARRAY_BUFFER, layer.col); gl.enableVertexAttribArray(this.loc.col);
    gl.vertexAttribPointer(this.loc.col, 3, gl.FLOAT, false, 0, 0);
    if (layer.index) {
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, layer.index);
      gl.drawElements(mode, layer.indexCount, gl.UNSIGNED_INT, 0);
    } else {
      gl.drawArrays(mode, 0, layer.count);
    }
  }

  /// Draws every layer with `viewProj` (column-major) into the bound framebuffer.
  draw(viewProj, { clear = true, background = [0.07, 0.08, 0.1, 1], meshAlpha = 1 } = {}) {
    const gl = this.gl;
    gl.useProgram(this.program);
    gl.enable(gl.DEPTH_TEST);
    if (clear) { gl.clearColor(...background); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT); }
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    this.drawLayer(this.mesh, gl.TRIANGLES, viewProj, 1, meshAlpha);
    this.drawLayer(this.cloud, gl.POINTS, viewProj, this.pointSize, 1);
    this.drawLayer(this.lines, gl.LINES, viewProj, 1, 1);
  }
}

/// Orbit controls for the inline view: drag to rotate, shift-drag or right-drag to pan,
/// wheel to zoom. Looks at the mock-up by default.
export class Orbit {
  constructor(canvas) {
    this.target = [0, 0, 0.9]; this.azimuth = -2.2; this.elevation = 0.45; this.distance = 6.5;
    let last = null, pan = false;
    canvas.addEventListener("contextmenu", (e) => e.preventDefault());
    canvas.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; pan = e.button === 2 || e.shiftKey; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointerup", () => { last = null; });
    canvas.addEventListener("pointermove", (e) => {
      if (!last) return;
      const dx = e.clientX - last[0], dy = e.clientY - last[1]; last = [e.clientX, e.clientY];
      if (pan) {
        const s = this.distance * 0.0015, ca = Math.cos(this.azimuth), sa = Math.sin(this.azimuth);
        // Move the target against the camera's right vector (−sin az, cos az, 0) and up.
        this.target[0] += sa * dx * s; this.target[1] -= ca * dx * s; this.target[2] += dy * s;
      } else {
        this.azimuth -= dx * 0.006; this.elevation = Math.max(-1.4, Math.min(1.4, this.elevation + dy * 0.006));
      }
    });
    canvas.addEventListener("wheel", (e) => { e.preventDefault(); this.distance *= Math.exp(e.deltaY * 0.001); }, { passive: false });
  }
  eye() {
    const ce = Math.cos(this.elevation);
    return [this.target[0] + this.distance * ce * Math.cos(this.azimuth), this.target[1] + this.distance * ce * Math.sin(this.azimuth), this.target[2] + this.distance * Math.sin(this.elevation)];
  }
  viewProj(aspect) {
    return mat4.mul(mat4.perspective(0.9, aspect, 0.05, 100), mat4.lookAt(this.eye(), this.target, [0, 0, 1]));
  }
}
