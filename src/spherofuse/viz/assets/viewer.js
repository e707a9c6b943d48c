/* spherofuse viewer: a self-contained 3D view of a run (particles and surface meshes) with a time slider,
 * and time-series plots of the run's tables.  No library, no network: a small z-buffered software
 * rasteriser on a 2D canvas (the same method as `spherofuse render`: shaded sphere impostors and
 * Phong-shaded triangles, orthographic camera), so it works in any browser, with or without WebGL.
 *
 * Data come either embedded (<script type="application/json" id="sf-data">, the report) or from a local
 * server (window.SF_LIVE = {api: "/api"}, `spherofuse view`), which is polled for new frames.
 */
(function () {
  "use strict";
  const SF = (window.SF = window.SF || {});
  SF.status = { ready: false, framesDrawn: 0, frames: 0, plots: 0, meshes: 0, errors: [] };

  function updateStatus() {
    const el = document.getElementById("sf-status");
    if (el) el.textContent = JSON.stringify(SF.status);
  }
  window.addEventListener("error", function (e) {
    SF.status.errors.push(String(e.message || e));
    updateStatus();
  });
  window.addEventListener("unhandledrejection", function (e) {
    SF.status.errors.push("unhandled rejection: " + String(e.reason));
    updateStatus();
  });

  // ------------------------------------------------------------------ decoding
  function b64bytes(s) {
    const bin = atob(s);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function decode(spec) {
    const buf = b64bytes(spec.data).buffer;
    switch (spec.dtype) {
      case "u16": return new Uint16Array(buf);
      case "u32": return new Uint32Array(buf);
      case "i32": return new Int32Array(buf);
      case "f32": return new Float32Array(buf);
      default: throw new Error("unknown dtype " + spec.dtype);
    }
  }
  // Arrays quantised to uint16 carry lo/hi (per component when `comp` > 1): x = lo + q / 65535 * (hi - lo).
  function dequant(spec, comp) {
    const raw = decode(spec);
    if (spec.dtype === "f32") return raw;
    const out = new Float32Array(raw.length);
    const lo = [].concat(spec.lo), hi = [].concat(spec.hi);
    for (let i = 0; i < raw.length; i++) {
      const c = comp > 1 ? i % comp : 0;
      out[i] = lo[c] + (raw[i] / 65535) * (hi[c] - lo[c]);
    }
    return out;
  }
  SF.decode = decode;
  SF.dequant = dequant;

  // ------------------------------------------------------------------- colours
  function lutColour(table, t, out, o) {
    if (!(t === t)) { out[o] = out[o + 1] = out[o + 2] = 0.6; return; }   // NaN -> grey
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    const x = t * (table.length - 1), i = Math.floor(x), f = x - i;
    const a = table[i], b = table[Math.min(i + 1, table.length - 1)];
    out[o] = a[0] + (b[0] - a[0]) * f;
    out[o + 1] = a[1] + (b[1] - a[1]) * f;
    out[o + 2] = a[2] + (b[2] - a[2]) * f;
  }
  function percentileRange(arrays, lo, hi) {
    const sample = [];
    for (const a of arrays) {
      const step = Math.max(1, Math.floor(a.length / 400));
      for (let i = 0; i < a.length; i += step) if (isFinite(a[i])) sample.push(a[i]);
    }
    if (!sample.length) return [0, 1];
    sample.sort(function (x, y) { return x - y; });
    let a = sample[Math.floor(lo * (sample.length - 1))], b = sample[Math.floor(hi * (sample.length - 1))];
    if (!(b > a)) { a = sample[0]; b = sample[sample.length - 1]; }
    if (!(b > a)) b = a + (Math.abs(a) > 0 ? Math.abs(a) * 1e-3 : 1);
    return [a, b];
  }
  function fmt(v) {
    if (!isFinite(v)) return String(v);
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(2);
    return String(Number(v.toPrecision(3)));
  }
  SF.fmt = fmt;

  // -------------------------------------------------------------------- camera
  const PRESETS = { side: [-90, 0], top: [-90, 90], front: [0, 0], oblique: [-60, 25], orbit: [-90, 20] };
  function basis(azDeg, elDeg) {
    const az = (azDeg * Math.PI) / 180, el = (elDeg * Math.PI) / 180;
    const back = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
    let up = [0, 0, 1];
    if (Math.abs(back[2]) > 0.999) {
      const s = back[2] > 0 ? 1 : -1;
      up = [-Math.cos(az) * s, -Math.sin(az) * s, 0];
    }
    let right = cross(up, back);
    right = norm(right);
    const u = norm(cross(back, right));
    return { right: right, up: u, back: back };
  }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

  // ------------------------------------------------------------------- viewer
  const LIGHT = norm([-0.45, 0.6, 0.66]);
  const HALF = norm([LIGHT[0], LIGHT[1], LIGHT[2] + 1]);
  const AMBIENT = 0.32, SPEC = 0.22;

  function shade(nx, ny, nz, r, g, b, out) {
    let ndl = nx * LIGHT[0] + ny * LIGHT[1] + nz * LIGHT[2];
    if (ndl < 0) ndl = 0;
    const ndh = nx * HALF[0] + ny * HALF[1] + nz * HALF[2];
    let s = 0;
    if (ndh > 0.5) { let p = ndh * ndh; p *= p; p *= p; p *= p; p *= p; s = SPEC * p; }
    const k = AMBIENT + (1 - AMBIENT) * ndl;
    out[0] = r * k + s; out[1] = g * k + s; out[2] = b * k + s;
  }

  function Viewer(root, data) {
    this.root = root;
    this.data = data;
    this.canvas = root.querySelector("canvas.sf-canvas");
    this.ctx = this.canvas.getContext("2d");
    this.frames = [];          // {frame, time, label, pos: Float32Array, fields: {name: Float32Array}}
    this.meshes = [];          // {frame, parts: [{spheroid, v: Float32Array, f: Uint32Array, nearest, n}]}
    this.k = 0;
    this.playing = false;
    this.fps = 15;
    this.listeners = [];
    const st = data.start || {};
    this.field = st.field || "spheroid";
    this.cmap = st.cmap || "viridis";
    const pr = PRESETS[st.camera] || PRESETS.oblique;
    this.orbit = st.camera === "orbit";
    this.az = pr[0]; this.el = pr[1]; this.zoom = 1;
    this.sizeScale = 1;
    this.showParticles = true;
    this.showSurfaces = false;
    this.ranges = {};
    this.spheroid = data.particles.spheroid;
    this.n = data.particles.n;
    this.radius = data.particles.radius;
    this.colours = data.spheroid_colours;
    this.cmaps = data.colormaps;
    this.tmp = new Float32Array(3);
    this.addFrames(data.particles);
    if (data.meshes) this.addMeshes(data.meshes);
    this.fit();
    this.buildControls();
    this.resize();
    const self = this;
    window.addEventListener("resize", function () { self.resize(); });
    this.bindMouse();
  }

  Viewer.prototype.addFrames = function (chunk) {
    const n = this.n;
    const pos = dequant(chunk.positions, 3);
    const fields = {};
    for (const name in chunk.fields || {}) fields[name] = dequant(chunk.fields[name], 1);
    for (let i = 0; i < chunk.frames.length; i++) {
      const fr = { frame: chunk.frames[i], time: chunk.time[i], label: chunk.labels[i],
        pos: pos.subarray(i * n * 3, (i + 1) * n * 3), fields: {} };
      for (const name in fields) fr.fields[name] = fields[name].subarray(i * n, (i + 1) * n);
      this.frames.push(fr);
    }
    this.fieldNames = ["spheroid"].concat(Object.keys(this.frames.length ? this.frames[0].fields : {}));
    this.ranges = {};
    SF.status.frames = this.frames.length;
  };

  Viewer.prototype.addMeshes = function (meshes) {
    for (const m of meshes.items) {
      const parts = [];
      for (const p of m.parts) {
        const v = dequant(p.vertices, 3);
        const f = decode(p.faces);
        const nearest = p.nearest ? decode(p.nearest) : null;
        parts.push({ spheroid: p.spheroid, v: v, f: f, nearest: nearest, n: vertexNormals(v, f) });
      }
      this.meshes.push({ frame: m.frame, parts: parts });
    }
    this.meshes.sort(function (a, b) { return a.frame - b.frame; });
    SF.status.meshes = this.meshes.length;
    if (this.meshes.length && this.data.start && this.data.start.surfaces) this.showSurfaces = true;
  };

  function vertexNormals(v, f) {
    const n = new Float32Array(v.length);
    for (let t = 0; t < f.length; t += 3) {
      const a = 3 * f[t], b = 3 * f[t + 1], c = 3 * f[t + 2];
      const ux = v[b] - v[a], uy = v[b + 1] - v[a + 1], uz = v[b + 2] - v[a + 2];
      const wx = v[c] - v[a], wy = v[c + 1] - v[a + 1], wz = v[c + 2] - v[a + 2];
      const nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;   // area-weighted
      for (const i of [a, b, c]) { n[i] += nx; n[i + 1] += ny; n[i + 2] += nz; }
    }
    for (let i = 0; i < n.length; i += 3) {
      const l = Math.hypot(n[i], n[i + 1], n[i + 2]) || 1;
      n[i] /= l; n[i + 1] /= l; n[i + 2] /= l;
    }
    return n;
  }

  Viewer.prototype.fit = function () {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const step = Math.max(1, Math.floor(this.frames.length / 40));
    for (let k = 0; k < this.frames.length; k += step) {
      const p = this.frames[k].pos;
      for (let i = 0; i < p.length; i += 3)
        for (let c = 0; c < 3; c++) {
          const x = p[i + c];
          if (x < lo[c]) lo[c] = x;
          if (x > hi[c]) hi[c] = x;
        }
    }
    if (!isFinite(lo[0])) { lo[0] = lo[1] = lo[2] = -1; hi[0] = hi[1] = hi[2] = 1; }
    const c = (this.centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2]);
    // radius of the smallest ball about the centre holding every particle: the view fits it from any side
    let r2 = 0;
    for (let k = 0; k < this.frames.length; k += step) {
      const p = this.frames[k].pos;
      for (let i = 0; i < p.length; i += 3) {
        const d = (p[i] - c[0]) ** 2 + (p[i + 1] - c[1]) ** 2 + (p[i + 2] - c[2]) ** 2;
        if (d > r2 && isFinite(d)) r2 = d;
      }
    }
    this.extent = Math.sqrt(r2) + this.radius || 1;
  };

  Viewer.prototype.resize = function () {
    const box = this.canvas.parentElement;
    const w = Math.max(240, Math.min(1400, box.clientWidth || 800));
    const h = Math.round(w * 0.5625);
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
      this.image = this.ctx.createImageData(w, h);
      this.depth = new Float32Array(w * h);
      this.bg = new Uint8ClampedArray(w * h * 4);
      const dark = document.body.classList.contains("sf-dark");
      const top = dark ? [41, 43, 51] : [250, 250, 252], bot = dark ? [13, 13, 18] : [214, 219, 230];
      for (let y = 0; y < h; y++) {
        const t = y / (h - 1);
        for (let x = 0; x < w; x++) {
          const o = 4 * (y * w + x);
          for (let c = 0; c < 3; c++) this.bg[o + c] = top[c] * (1 - t) + bot[c] * t;
          this.bg[o + 3] = 255;
        }
      }
    }
    this.draw();
  };

  Viewer.prototype.range = function (name) {
    if (!this.ranges[name]) {
      const arrs = [];
      const step = Math.max(1, Math.floor(this.frames.length / 32));
      for (let k = 0; k < this.frames.length; k += step) arrs.push(this.frames[k].fields[name]);
      this.ranges[name] = percentileRange(arrs, 0.01, 0.99);
    }
    return this.ranges[name];
  };

  Viewer.prototype.particleColours = function (fr) {
    const n = this.n, out = new Float32Array(n * 3);
    if (this.field === "spheroid" || !fr.fields[this.field]) {
      for (let i = 0; i < n; i++) {
        const c = this.colours[this.spheroid[i] % this.colours.length];
        out[3 * i] = c[0]; out[3 * i + 1] = c[1]; out[3 * i + 2] = c[2];
      }
      return out;
    }
    const vals = fr.fields[this.field], r = this.range(this.field), table = this.cmaps[this.cmap];
    const span = r[1] - r[0];
    for (let i = 0; i < n; i++) lutColour(table, (vals[i] - r[0]) / span, out, 3 * i);
    return out;
  };

  Viewer.prototype.meshFor = function (frame) {
    let best = null;
    for (const m of this.meshes) if (m.frame <= frame) best = m;
    return best || this.meshes[0] || null;
  };

  Viewer.prototype.draw = function () {
    if (!this.image || !this.frames.length) return;
    const W = this.canvas.width, H = this.canvas.height;
    const px = this.image.data, depth = this.depth;
    px.set(this.bg);
    depth.fill(Infinity);
    const fr = this.frames[Math.min(this.k, this.frames.length - 1)];
    let az = this.az;
    if (this.orbit) az += (360 * this.k) / Math.max(1, this.frames.length);
    const B = basis(az, this.el);
    const scale = (0.92 * Math.min(W, H)) / (2 * this.extent) * this.zoom;
    this.scale = scale;
    const cx = this.centre[0], cy = this.centre[1], cz = this.centre[2];
    const rgb = this.particleColours(fr);
    const sh = this.tmp;
    if (this.showParticles) {
      const p = fr.pos, n = this.n, rw = this.radius * this.sizeScale, rp = rw * scale;
      for (let i = 0; i < n; i++) {
        const dx = p[3 * i] - cx, dy = p[3 * i + 1] - cy, dz = p[3 * i + 2] - cz;
        const sx = W / 2 + (dx * B.right[0] + dy * B.right[1] + dz * B.right[2]) * scale;
        const sy = H / 2 - (dx * B.up[0] + dy * B.up[1] + dz * B.up[2]) * scale;
        const sz = -(dx * B.back[0] + dy * B.back[1] + dz * B.back[2]);
        if (!isFinite(sx) || !isFinite(sy)) continue;
        const y0 = Math.max(0, Math.floor(sy - rp)), y1 = Math.min(H - 1, Math.ceil(sy + rp));
        const inv = 1 / rp, r = rgb[3 * i], g = rgb[3 * i + 1], b = rgb[3 * i + 2];
        for (let y = y0; y <= y1; y++) {
          const qy = (y + 0.5 - sy) * inv, q0 = 1 - qy * qy;
          if (q0 <= 0) continue;
          const hw = Math.sqrt(q0) * rp;
          const x0 = Math.max(0, Math.floor(sx - hw)), x1 = Math.min(W - 1, Math.ceil(sx + hw));
          for (let x = x0; x <= x1; x++) {
            const qx = (x + 0.5 - sx) * inv, q = qx * qx + qy * qy;
            if (q >= 1) continue;
            const nz = Math.sqrt(1 - q), d = sz - nz * rw, o = y * W + x;
            if (d >= depth[o]) continue;
            depth[o] = d;
            shade(qx, -qy, nz, r, g, b, sh);
            px[4 * o] = sh[0] * 255; px[4 * o + 1] = sh[1] * 255; px[4 * o + 2] = sh[2] * 255;
          }
        }
      }
    }
    if (this.showSurfaces && this.meshes.length) {
      const m = this.meshFor(fr.frame);
      if (m) for (const part of m.parts) this.drawPart(part, B, scale, rgb, W, H);
      this.meshShown = m ? m.frame : null;
    } else this.meshShown = null;
    // outlines where depth jumps (silhouettes)
    const jump = 0.6 * this.radius;
    for (let y = 0; y < H; y++)
      for (let x = 0; x < W; x++) {
        const o = y * W + x, d = depth[o];
        if (d === Infinity) continue;
        let edge = false;
        if (x + 1 < W && depth[o + 1] - d > jump) edge = true;
        else if (x > 0 && depth[o - 1] - d > jump) edge = true;
        else if (y + 1 < H && depth[o + W] - d > jump) edge = true;
        else if (y > 0 && depth[o - W] - d > jump) edge = true;
        if (edge) { px[4 * o] *= 0.65; px[4 * o + 1] *= 0.65; px[4 * o + 2] *= 0.65; }
      }
    this.ctx.putImageData(this.image, 0, 0);
    this.overlay(fr);
    SF.status.framesDrawn++;
    SF.status.field = this.field;
    SF.status.surfacesShown = this.meshShown;
    if (!SF.status.ready) { SF.status.ready = true; }
    updateStatus();
  };

  Viewer.prototype.drawPart = function (part, B, scale, prgb, W, H) {
    const v = part.v, f = part.f, nv = v.length / 3, nrm = part.n;
    const sx = new Float32Array(nv), sy = new Float32Array(nv), sz = new Float32Array(nv);
    const cn = new Float32Array(nv * 3), col = new Float32Array(nv * 3);
    const cx = this.centre[0], cy = this.centre[1], cz = this.centre[2];
    const spCol = part.spheroid >= 0 ? this.colours[part.spheroid % this.colours.length] : null;
    const bySpheroid = this.field === "spheroid";
    for (let i = 0; i < nv; i++) {
      const dx = v[3 * i] - cx, dy = v[3 * i + 1] - cy, dz = v[3 * i + 2] - cz;
      sx[i] = W / 2 + (dx * B.right[0] + dy * B.right[1] + dz * B.right[2]) * scale;
      sy[i] = H / 2 - (dx * B.up[0] + dy * B.up[1] + dz * B.up[2]) * scale;
      sz[i] = -(dx * B.back[0] + dy * B.back[1] + dz * B.back[2]);
      const nx = nrm[3 * i], ny = nrm[3 * i + 1], nz = nrm[3 * i + 2];
      cn[3 * i] = nx * B.right[0] + ny * B.right[1] + nz * B.right[2];
      cn[3 * i + 1] = nx * B.up[0] + ny * B.up[1] + nz * B.up[2];
      cn[3 * i + 2] = nx * B.back[0] + ny * B.back[1] + nz * B.back[2];
      if (bySpheroid && spCol) { col[3 * i] = spCol[0]; col[3 * i + 1] = spCol[1]; col[3 * i + 2] = spCol[2]; }
      else if (part.nearest) {
        const j = part.nearest[i];
        col[3 * i] = prgb[3 * j]; col[3 * i + 1] = prgb[3 * j + 1]; col[3 * i + 2] = prgb[3 * j + 2];
      } else { col[3 * i] = col[3 * i + 1] = col[3 * i + 2] = 0.7; }
    }
    const px = this.image.data, depth = this.depth, sh = this.tmp;
    for (let t = 0; t < f.length; t += 3) {
      const a = f[t], b = f[t + 1], c = f[t + 2];
      const ax = sx[a], ay = sy[a], bx = sx[b], by = sy[b], qx = sx[c], qy = sy[c];
      const area = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax);
      if (area === 0 || !isFinite(area)) continue;
      const inv = 1 / area;
      const x0 = Math.max(0, Math.floor(Math.min(ax, bx, qx))), x1 = Math.min(W - 1, Math.ceil(Math.max(ax, bx, qx)));
      const y0 = Math.max(0, Math.floor(Math.min(ay, by, qy))), y1 = Math.min(H - 1, Math.ceil(Math.max(ay, by, qy)));
      for (let y = y0; y <= y1; y++) {
        const yy = y + 0.5;
        for (let x = x0; x <= x1; x++) {
          const xx = x + 0.5;
          const w0 = ((bx - xx) * (qy - yy) - (by - yy) * (qx - xx)) * inv;
          const w1 = ((qx - xx) * (ay - yy) - (qy - yy) * (ax - xx)) * inv;
          const w2 = 1 - w0 - w1;
          if (w0 < 0 || w1 < 0 || w2 < 0) continue;
          const d = w0 * sz[a] + w1 * sz[b] + w2 * sz[c], o = y * W + x;
          if (d >= depth[o]) continue;
          depth[o] = d;
          let nx = w0 * cn[3 * a] + w1 * cn[3 * b] + w2 * cn[3 * c];
          let ny = w0 * cn[3 * a + 1] + w1 * cn[3 * b + 1] + w2 * cn[3 * c + 1];
          let nz = w0 * cn[3 * a + 2] + w1 * cn[3 * b + 2] + w2 * cn[3 * c + 2];
          const l = Math.hypot(nx, ny, nz) || 1;
          nx /= l; ny /= l; nz /= l;
          if (nz < 0) { nx = -nx; ny = -ny; nz = -nz; }
          shade(nx, ny, nz, w0 * col[3 * a] + w1 * col[3 * b] + w2 * col[3 * c],
            w0 * col[3 * a + 1] + w1 * col[3 * b + 1] + w2 * col[3 * c + 1],
            w0 * col[3 * a + 2] + w1 * col[3 * b + 2] + w2 * col[3 * c + 2], sh);
          px[4 * o] = sh[0] * 255; px[4 * o + 1] = sh[1] * 255; px[4 * o + 2] = sh[2] * 255;
        }
      }
    }
  };

  Viewer.prototype.overlay = function (fr) {
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height;
    const dark = document.body.classList.contains("sf-dark");
    ctx.fillStyle = dark ? "#eee" : "#15151a";
    ctx.font = Math.max(12, Math.round(H / 26)) + "px sans-serif";
    ctx.fillText(fr.label, 12, 12 + Math.max(12, H / 26));
    ctx.font = Math.max(10, Math.round(H / 40)) + "px sans-serif";
    let sub = "frame " + fr.frame;
    if (this.meshShown !== null && this.meshShown !== undefined && this.meshShown !== fr.frame)
      sub += " · surface of frame " + this.meshShown;
    ctx.fillText(sub, 12, 16 + Math.max(12, H / 26) + Math.max(10, H / 40));
    // scale bar
    const L = this.data.length || { factor: 1, unit: "sim. units" };
    const target = (0.2 * W) / this.scale * L.factor;
    const e = Math.floor(Math.log10(target));
    let len = Math.pow(10, e);
    for (const m of [5, 2, 1]) if (m * Math.pow(10, e) <= target) { len = m * Math.pow(10, e); break; }
    const pxLen = (len / L.factor) * this.scale;
    ctx.fillRect(12, H - 18, pxLen, Math.max(3, H / 180));
    // "1 sim. unit", "2 sim. units"
    const unit = len === 1 && L.unit.endsWith("units") ? L.unit.slice(0, -1) : L.unit;
    ctx.fillText(fmt(len) + " " + unit, 12, H - 24);
  };

  Viewer.prototype.setFrame = function (k) {
    k = Math.max(0, Math.min(this.frames.length - 1, k | 0));
    this.k = k;
    if (this.slider) { this.slider.max = String(this.frames.length - 1); this.slider.value = String(k); }
    const fr = this.frames[k];
    if (this.label) this.label.textContent = fr.label + " (frame " + fr.frame + ", " + (k + 1) + "/" + this.frames.length + ")";
    this.draw();
    for (const cb of this.listeners) cb(fr);
    SF.status.frame = fr.frame;
    updateStatus();
  };

  Viewer.prototype.play = function (on) {
    this.playing = on;
    if (this.playBtn) this.playBtn.textContent = on ? "❚❚ pause" : "▶ play";
    if (!on) return;
    const self = this;
    let last = performance.now();
    function tick(now) {
      if (!self.playing) return;
      if (now - last >= 1000 / self.fps) {
        last = now;
        self.setFrame(self.k + 1 >= self.frames.length ? (self.live ? self.k : 0) : self.k + 1);
      }
      requestAnimationFrame(tick);
    }
    requestAnimationFrame(tick);
  };

  function el(tag, attrs, text) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  Viewer.prototype.buildControls = function () {
    const self = this;
    const bar = this.root.querySelector(".sf-controls");
    bar.innerHTML = "";
    this.playBtn = el("button", { type: "button", class: "sf-play" }, "▶ play");
    this.playBtn.onclick = function () { self.play(!self.playing); };
    this.slider = el("input", { type: "range", min: "0", max: String(this.frames.length - 1), value: "0", class: "sf-slider" });
    this.slider.oninput = function () { self.setFrame(+self.slider.value); };
    this.label = el("span", { class: "sf-label" });
    const row1 = el("div", { class: "sf-row" });
    row1.append(this.playBtn, this.slider, this.label);
    const row2 = el("div", { class: "sf-row" });
    const fieldSel = el("select", { class: "sf-field", title: "colour by" });
    this.fieldSel = fieldSel;
    this.fillFields();
    fieldSel.onchange = function () { self.field = fieldSel.value; self.legend(); self.draw(); };
    const cmapSel = el("select", { class: "sf-cmap", title: "colour map" });
    for (const c in this.cmaps) cmapSel.append(el("option", { value: c }, c));
    cmapSel.value = this.cmap;
    cmapSel.onchange = function () { self.cmap = cmapSel.value; self.legend(); self.draw(); };
    const camSel = el("select", { class: "sf-camera", title: "camera preset" });
    for (const c in PRESETS) camSel.append(el("option", { value: c }, c));
    camSel.value = (this.data.start && this.data.start.camera) || "oblique";
    camSel.onchange = function () {
      const p = PRESETS[camSel.value];
      self.az = p[0]; self.el = p[1]; self.zoom = 1; self.orbit = camSel.value === "orbit"; self.draw();
    };
    const speed = el("select", { class: "sf-speed", title: "frames per second" });
    for (const s of [5, 15, 30, 60]) speed.append(el("option", { value: String(s) }, s + " fps"));
    speed.value = String(this.fps);
    speed.onchange = function () { self.fps = +speed.value; };
    const pChk = el("input", { type: "checkbox", class: "sf-particles" });
    pChk.checked = this.showParticles;
    pChk.onchange = function () { self.showParticles = pChk.checked; self.draw(); };
    const sChk = el("input", { type: "checkbox", class: "sf-surfaces" });
    sChk.checked = this.showSurfaces;
    sChk.disabled = !this.meshes.length;
    sChk.onchange = function () { self.showSurfaces = sChk.checked; self.draw(); };
    this.surfChk = sChk;
    const size = el("input", { type: "range", min: "0.3", max: "1.6", step: "0.05", value: "1", class: "sf-size", title: "particle size" });
    size.oninput = function () { self.sizeScale = +size.value; self.draw(); };
    function lab(text, ctl) { const l = el("label", {}, text + " "); l.append(ctl); return l; }
    row2.append(lab("colour", fieldSel), lab("map", cmapSel), lab("camera", camSel), lab("speed", speed),
      lab("particles", pChk), lab("surfaces" + (this.meshes.length ? "" : " (none)"), sChk), lab("size", size));
    this.legendBox = el("div", { class: "sf-legend" });
    bar.append(row1, row2, this.legendBox);
    this.legend();
    this.setFrame(0);
  };

  Viewer.prototype.fillFields = function () {
    const sel = this.fieldSel;
    const keep = this.field;
    sel.innerHTML = "";
    for (const f of this.fieldNames) sel.append(el("option", { value: f }, f === "velocity" ? "|velocity|" : f));
    sel.value = this.fieldNames.indexOf(keep) >= 0 ? keep : "spheroid";
    this.field = sel.value;
  };

  Viewer.prototype.legend = function () {
    const box = this.legendBox;
    box.innerHTML = "";
    if (this.field === "spheroid") {
      const ns = this.data.spheroids ? this.data.spheroids.length : 1;
      for (let s = 0; s < Math.min(ns, 12); s++) {
        const c = this.colours[s % this.colours.length];
        const chip = el("span", { class: "sf-chip" });
        chip.style.background = "rgb(" + c.map(function (x) { return Math.round(255 * x); }).join(",") + ")";
        const item = el("span", { class: "sf-legend-item" });
        item.append(chip, document.createTextNode(" spheroid " + s));
        box.append(item);
      }
      return;
    }
    const r = this.range(this.field), table = this.cmaps[this.cmap];
    const cv = el("canvas", { width: "220", height: "12", class: "sf-colourbar" });
    const g = cv.getContext("2d"), out = new Float32Array(3);
    for (let x = 0; x < 220; x++) {
      lutColour(table, x / 219, out, 0);
      g.fillStyle = "rgb(" + Math.round(out[0] * 255) + "," + Math.round(out[1] * 255) + "," + Math.round(out[2] * 255) + ")";
      g.fillRect(x, 0, 1, 12);
    }
    box.append(el("span", {}, (this.field === "velocity" ? "|velocity|" : this.field) + "  " + fmt(r[0]) + " "), cv,
      el("span", {}, " " + fmt(r[1])));
  };

  Viewer.prototype.bindMouse = function () {
    const self = this, c = this.canvas;
    let drag = null;
    c.addEventListener("pointerdown", function (e) { drag = [e.clientX, e.clientY]; c.setPointerCapture(e.pointerId); });
    c.addEventListener("pointermove", function (e) {
      if (!drag) return;
      self.az -= (e.clientX - drag[0]) * 0.4;
      self.el = Math.max(-89.5, Math.min(89.5, self.el + (e.clientY - drag[1]) * 0.4));
      drag = [e.clientX, e.clientY];
      self.draw();
    });
    c.addEventListener("pointerup", function () { drag = null; });
    c.addEventListener("wheel", function (e) {
      e.preventDefault();
      self.zoom *= Math.exp(-e.deltaY * 0.0015);
      self.zoom = Math.max(0.2, Math.min(20, self.zoom));
      self.draw();
    }, { passive: false });
  };

  // -------------------------------------------------------------------- plots
  const PALETTE = ["#d62728", "#2ca02c", "#1f77b4", "#ff7f0e", "#9467bd", "#17becf", "#bcbd22", "#e377c2", "#8c564b", "#7f7f7f"];

  // An axis range with room for ticks: a constant or nearly constant series (a range below ~1e-9 of its
  // magnitude, down to the last bit of a double) is padded, else the tick step would not advance a float.
  function padRange(lo, hi) {
    const scale = Math.max(Math.abs(lo), Math.abs(hi));
    if (!(hi - lo > scale * 1e-9)) { const d = scale > 0 ? scale * 0.05 : 1; lo -= d; hi += d; }
    return [lo, hi];
  }
  function niceTicks(lo, hi, n) {
    [lo, hi] = padRange(lo, hi);
    const raw = (hi - lo) / n, e = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / e, step = (m < 1.5 ? 1 : m < 3 ? 2 : m < 7 ? 5 : 10) * e;
    const ticks = [], first = Math.ceil(lo / step);
    // ticks by index, not by repeated addition, and never more than a screenful
    for (let k = 0; k <= 4 * n + 2; k++) {
      const t = (first + k) * step;
      if (!(t <= hi + step * 1e-9)) break;
      ticks.push(Math.abs(t) < step * 1e-9 ? 0 : t);
    }
    ticks.step = step;
    return ticks;
  }
  function tickText(t, step) {
    const a = Math.max(Math.abs(t), step);
    if (a >= 1e5 || a < 1e-3) return t.toExponential(Math.min(20, Math.max(0, Math.ceil(Math.log10(a / step)) - 1)));
    return t.toFixed(Math.max(0, -Math.floor(Math.log10(step) + 1e-9)));
  }

  function Plot(container, spec) {
    // spec: {title, xlabel, x: [...], series: [{name, y: [...]}], frames: [...] or null}
    this.spec = spec;
    this.box = el("div", { class: "sf-plot" });
    this.canvas = el("canvas", { class: "sf-plot-canvas" });
    this.box.append(this.canvas);
    container.append(this.box);
    this.cursor = null;
    const self = this;
    this.canvas.addEventListener("click", function (e) {
      if (!self.onSeek) return;
      const r = self.canvas.getBoundingClientRect();
      const x = self.x0 + ((e.clientX - r.left - self.m.l) / (r.width - self.m.l - self.m.r)) * (self.x1 - self.x0);
      self.onSeek(x);
    });
  }
  Plot.prototype.draw = function () {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = Math.max(200, this.box.clientWidth || 360), h = 220;
    c.width = w * dpr; c.height = h * dpr; c.style.width = w + "px"; c.style.height = h + "px";
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const m = (this.m = { l: 58, r: 12, t: 24, b: 36 });
    const xs = this.spec.x;
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (const v of xs) if (isFinite(v)) { x0 = Math.min(x0, v); x1 = Math.max(x1, v); }
    for (const s of this.spec.series) for (const v of s.y) if (v !== null && isFinite(v)) { y0 = Math.min(y0, v); y1 = Math.max(y1, v); }
    if (!isFinite(x0)) { x0 = 0; x1 = 1; }
    if (!isFinite(y0)) { y0 = 0; y1 = 1; }
    if (!(x1 > x0)) x1 = x0 + 1;
    [x0, x1] = padRange(x0, x1);
    [y0, y1] = padRange(y0, y1);
    const pad = (y1 - y0) * 0.06; y0 -= pad; y1 += pad;
    this.x0 = x0; this.x1 = x1;
    const X = function (v) { return m.l + ((v - x0) / (x1 - x0)) * (w - m.l - m.r); };
    const Y = function (v) { return h - m.b - ((v - y0) / (y1 - y0)) * (h - m.t - m.b); };
    g.fillStyle = "#fff"; g.fillRect(0, 0, w, h);
    g.strokeStyle = "#ddd"; g.fillStyle = "#333"; g.font = "11px sans-serif"; g.lineWidth = 1;
    g.textAlign = "right";
    const yt = niceTicks(y0, y1, 4), xt = niceTicks(x0, x1, 5);
    for (const t of yt) { g.beginPath(); g.moveTo(m.l, Y(t)); g.lineTo(w - m.r, Y(t)); g.stroke(); g.fillText(tickText(t, yt.step), m.l - 4, Y(t) + 4); }
    g.textAlign = "center";
    for (const t of xt) { g.beginPath(); g.moveTo(X(t), m.t); g.lineTo(X(t), h - m.b); g.stroke(); g.fillText(tickText(t, xt.step), X(t), h - m.b + 14); }
    g.fillText(this.spec.xlabel, (m.l + w - m.r) / 2, h - 6);
    g.font = "bold 12px sans-serif"; g.textAlign = "left";
    g.fillText(this.spec.title, m.l, 15);
    g.strokeStyle = "#888"; g.strokeRect(m.l, m.t, w - m.l - m.r, h - m.t - m.b);
    this.spec.series.forEach(function (s, i) {
      g.strokeStyle = PALETTE[i % PALETTE.length]; g.lineWidth = 1.6; g.beginPath();
      let pen = false;
      for (let k = 0; k < xs.length; k++) {
        const v = s.y[k];
        if (v === null || !isFinite(v) || !isFinite(xs[k])) { pen = false; continue; }
        if (pen) g.lineTo(X(xs[k]), Y(v)); else { g.moveTo(X(xs[k]), Y(v)); pen = true; }
      }
      g.stroke();
    });
    if (this.spec.series.length > 1) {
      g.font = "11px sans-serif"; g.textAlign = "right";
      this.spec.series.forEach(function (s, i) { g.fillStyle = PALETTE[i % PALETTE.length]; g.fillText(s.name, w - m.r - 4, m.t + 12 + 12 * i); });
    }
    if (this.cursor !== null && isFinite(this.cursor)) {
      g.strokeStyle = "rgba(0,0,0,0.55)"; g.setLineDash([4, 3]); g.beginPath();
      g.moveTo(X(this.cursor), m.t); g.lineTo(X(this.cursor), h - m.b); g.stroke(); g.setLineDash([]);
    }
  };

  function buildPlots(container, tables, viewer) {
    container.innerHTML = "";
    const plots = [];
    for (const t of tables || []) {
      const head = el("h3", {}, t.name + " (" + t.rows + " rows)");
      const grid = el("div", { class: "sf-plot-grid" });
      container.append(head, grid);
      for (const p of t.plots) {
        const pl = new Plot(grid, { title: p.title, xlabel: t.xlabel, x: t.x, series: p.series });
        pl.frames = t.frame || null;
        pl.table = t;
        plots.push(pl);
      }
    }
    function cursorFor(pl, fr) {
      const t = pl.table;
      if (t.frame) {
        const i = t.frame.indexOf(fr.frame);
        if (i >= 0) return t.x[i];
      }
      return t.xIsHours && viewer && viewer.data.units && viewer.data.units.time_h ? fr.time * viewer.data.units.time_h : fr.time;
    }
    for (const pl of plots) {
      pl.onSeek = function (x) {
        if (!viewer) return;
        // nearest viewer frame to this x
        let best = 0, bd = Infinity;
        viewer.frames.forEach(function (fr, k) { const d = Math.abs(cursorFor(pl, fr) - x); if (d < bd) { bd = d; best = k; } });
        viewer.setFrame(best);
      };
    }
    if (viewer) {
      if (viewer.plotListener) viewer.listeners.splice(viewer.listeners.indexOf(viewer.plotListener), 1);
      viewer.plotListener = function (fr) { for (const pl of plots) { pl.cursor = cursorFor(pl, fr); pl.draw(); } };
      viewer.listeners.push(viewer.plotListener);
      if (viewer.frames.length) { const fr = viewer.frames[viewer.k]; for (const pl of plots) pl.cursor = cursorFor(pl, fr); }
    }
    for (const pl of plots) pl.draw();
    SF.status.plots = plots.length;
    updateStatus();
    SF.plots = plots;
    if (!SF.plotResize) {
      SF.plotResize = true;
      window.addEventListener("resize", function () { for (const pl of SF.plots || []) pl.draw(); });
    }
    return plots;
  }

  // ------------------------------------------------------------------ live mode
  function live(viewer, api, plotsBox) {
    viewer.live = true;
    let generation = viewer.data.generation || 0;
    let busy = false, tablesSig = null;
    const statusEl = document.getElementById("sf-live-status");
    async function poll() {
      if (busy) return;
      busy = true;
      try {
        const fs = viewer.frames, next = fs.length ? fs[fs.length - 1].frame + 1 : 0;
        const r = await fetch(api + "/frames?from=" + next + "&generation=" + generation);
        const j = await r.json();
        if (statusEl) statusEl.textContent = j.state;
        if (j.generation !== generation) { location.reload(); return; }
        if (j.chunk && j.chunk.frames.length) {
          const atEnd = viewer.k >= viewer.frames.length - 1;
          viewer.addFrames(j.chunk);
          viewer.fit();
          viewer.fillFields();
          if (atEnd) viewer.setFrame(viewer.frames.length - 1); else viewer.setFrame(viewer.k);
        }
        if (j.tables_sig !== tablesSig) {
          const first = tablesSig === null;
          tablesSig = j.tables_sig;
          if (!first) {
            const t = await (await fetch(api + "/tables")).json();
            buildPlots(plotsBox, t.tables, viewer);
          }
        }
      } catch (e) {
        if (statusEl) statusEl.textContent = "server not reachable (" + e + ")";
      } finally { busy = false; }
    }
    setInterval(poll, 1000);
  }

  function paramsForm(api) {
    const box = document.getElementById("sf-params");
    if (!box) return;
    fetch(api + "/params").then(function (r) { return r.json(); }).then(function (j) {
      box.innerHTML = "";
      if (!j.params.length) { box.textContent = "no numeric material parameters in the scenario"; return; }
      const form = el("form", { class: "sf-params-form" });
      for (const p of j.params) {
        const l = el("label", { title: p.default ? "default of the resolved scenario" : "" },
          p.material + "." + p.key + (p.default ? " (default)" : "") + " ");
        const inp = el("input", { type: "number", step: "any", value: String(p.value), "data-material": p.material, "data-key": p.key });
        l.append(inp);
        form.append(l);
      }
      const btn = el("button", { type: "submit" }, "run again with these values");
      form.append(btn);
      form.onsubmit = async function (e) {
        e.preventDefault();
        const edits = [];
        for (const inp of form.querySelectorAll("input")) edits.push({ material: inp.dataset.material, key: inp.dataset.key, value: +inp.value });
        const r = await fetch(api + "/rerun", { method: "POST", headers: { "Content-Type": "application/json", "X-Spherofuse-Token": window.SF_LIVE.token || "" }, body: JSON.stringify({ edits: edits }) });
        const t = await r.json();
        const st = document.getElementById("sf-live-status");
        if (st) st.textContent = t.state || t.error;
      };
      box.append(form);
    });
  }

  // Settings from the address: #frame=K&field=NAME&cmap=NAME&camera=NAME&surfaces=1&particles=0&play=1
  function applyHash(viewer) {
    const h = new URLSearchParams((location.hash || "").replace(/^#/, ""));
    const set = function (cls, value) {
      const e = viewer.root.querySelector(cls);
      if (!e || value === null) return;
      if (e.type === "checkbox") e.checked = value === "1"; else e.value = value;
      e.dispatchEvent(new Event("change"));
    };
    set(".sf-field", h.get("field"));
    set(".sf-cmap", h.get("cmap"));
    set(".sf-camera", h.get("camera"));
    set(".sf-particles", h.get("particles"));
    set(".sf-surfaces", h.get("surfaces"));
    if (h.get("frame") !== null) {       // a trajectory frame index: the nearest embedded frame
      const want = +h.get("frame");
      let best = 0;
      viewer.frames.forEach(function (fr, k) {
        if (Math.abs(fr.frame - want) < Math.abs(viewer.frames[best].frame - want)) best = k;
      });
      viewer.setFrame(best);
    }
    if (h.get("play") === "1") viewer.play(true);
  }

  // --------------------------------------------------------------------- boot
  async function boot() {
    try {
      let data;
      const api = window.SF_LIVE && window.SF_LIVE.api;
      if (api) data = await (await fetch(api + "/data")).json();
      else data = JSON.parse(document.getElementById("sf-data").textContent);
      SF.data = data;
      const root = document.getElementById("sf-viewer");
      let viewer = null;
      if (root && data.particles && data.particles.frames.length) {
        viewer = new Viewer(root, data);
        SF.viewer = viewer;
      } else if (root) {
        root.querySelector(".sf-controls").textContent = "no frames yet";
      }
      const plotsBox = document.getElementById("sf-plots");
      if (plotsBox) buildPlots(plotsBox, data.tables, viewer);
      if (viewer) applyHash(viewer);
      if (api && viewer) live(viewer, api, plotsBox);
      else if (api) {   // no frame yet: wait for the first ones, then start over with them
        setInterval(async function () {
          try {
            const j = await (await fetch(api + "/frames?from=0")).json();
            const st = document.getElementById("sf-live-status");
            if (st) st.textContent = j.state;
            if (j.chunk && j.chunk.frames.length) location.reload();
          } catch (e) { /* server gone: keep the page */ }
        }, 1000);
      }
      if (api) paramsForm(api);
      SF.status.ready = true;
      updateStatus();
    } catch (e) {
      SF.status.errors.push("boot: " + (e && e.stack ? e.stack : e));
      updateStatus();
      throw e;
    }
  }
  SF.Viewer = Viewer;
  SF.buildPlots = buildPlots;
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", boot);
  else boot();
})();
