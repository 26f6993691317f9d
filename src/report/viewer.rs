//! An offline viewer for the enriched GLB: one HTML fragment (a `<canvas>`, layer toggles and an
//! inline script) that needs no network, no npm and no external file but the GLB.
//!
//! The script parses the GLB (JSON and BIN chunks) itself, decodes the embedded PNG/JPEG
//! textures with `createImageBitmap`, and draws with WebGL (2, else 1): the triangle primitives
//! with a head-light Lambert shading, LINES primitives (the HSI camera frustum, target markers)
//! unlit, and a dot at the origin of every node that carries lines (a target, the camera
//! centre). Drag orbits, the wheel zooms, a double click restores the first view, which looks
//! through the glTF camera when there is one (the HSI camera). Toggles: one radio button per
//! `KHR_materials_variants` variant (photo texture, HSI clusters, HSI pseudo-RGB, ...) and one
//! checkbox per top-level node without triangles (pXRF targets, Raman targets, HSI camera).
//!
//! Browsers refuse `fetch()` of a `file://` URL, so a report opened from disk must embed the GLB
//! as a `data:` URI ([`glb_data_uri`]); the script decodes those itself. Embed up to
//! [`super::MAX_INLINE_GLB`] (16 MiB, which is about 21 MiB of base64 in the page); beyond, pass a
//! relative URL and serve the folder over HTTP.
//!
//! Memory (browser side): the GLB bytes, one copy of each accessor as a typed array until it is
//! uploaded, and the decoded textures.

use super::html::escape;

/// The `data:` URI of GLB bytes (base64), for [`enriched_viewer_html`].
pub fn glb_data_uri(glb: &[u8]) -> String {
    format!("data:model/gltf-binary;base64,{}", super::base64(glb))
}

/// The viewer as an HTML fragment for the body of a page; `glb_url` is a relative URL or a
/// `data:` URI (see the module docs for the size to embed). The fragment can appear several
/// times in one page.
pub fn enriched_viewer_html(glb_url: &str) -> String {
    viewer_html(glb_url, None)
}

/// The fragment, with the variant shown first (by name; the primitive's default when `None`
/// or unknown).
fn viewer_html(glb_url: &str, initial_variant: Option<&str>) -> String {
    format!(
        "<div class=\"sherd-viewer\" data-glb=\"{}\" data-variant=\"{}\">\n<style>{STYLE}</style>\n\
         <canvas width=\"800\" height=\"600\"></canvas>\n\
         <div class=\"sv-controls\"></div>\n<p class=\"sv-status\">Loading the model...</p>\n\
         <script>\n{SCRIPT}</script>\n</div>\n",
        escape(glb_url),
        escape(initial_variant.unwrap_or(""))
    )
}

const STYLE: &str = ".sherd-viewer{max-width:800px}\
.sherd-viewer canvas{width:100%;max-width:800px;aspect-ratio:4/3;border:1px solid #ccc;\
background:#f8f8f8;touch-action:none;cursor:grab;display:block}\
.sherd-viewer .sv-controls{margin:4px 0;font-size:small}\
.sherd-viewer .sv-controls label{margin-right:12px;white-space:nowrap}\
.sherd-viewer .sv-status{font-size:small;color:#666;margin:2px 0}";

/// The viewer's script: plain ES2017, no imports.
const SCRIPT: &str = r#"(function () {
'use strict';
const root = document.currentScript.parentElement;
const canvas = root.querySelector('canvas');
const controls = root.querySelector('.sv-controls');
const status = root.querySelector('.sv-status');
const say = (t) => { status.textContent = t; };

// GLB bytes: data: URIs are decoded here (fetch of file:// pages is refused anyway).
async function glbBytes(url) {
  if (url.startsWith('data:')) {
    const bin = atob(url.slice(url.indexOf(',') + 1));
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  const r = await fetch(url);
  if (!r.ok) throw new Error('cannot load ' + url + ' (HTTP ' + r.status + ')');
  return new Uint8Array(await r.arrayBuffer());
}

function parseGlb(bytes) {
  const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.length < 20 || dv.getUint32(0, true) !== 0x46546C67) throw new Error('not a GLB file');
  let off = 12, json = null, bin = new Uint8Array(0);
  while (off + 8 <= bytes.length) {
    const len = dv.getUint32(off, true), type = dv.getUint32(off + 4, true);
    const chunk = bytes.subarray(off + 8, off + 8 + len);
    if (type === 0x4E4F534A) json = JSON.parse(new TextDecoder().decode(chunk));
    else if (type === 0x004E4942) bin = chunk;
    off += 8 + len;
  }
  if (!json) throw new Error('GLB without JSON chunk');
  return { json, bin };
}

const COMPONENTS = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array,
  5125: Uint32Array, 5126: Float32Array };
const WIDTH = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT4: 16 };

// An accessor as a tightly packed typed array (normalised integers as floats in 0..1).
function accessor(g, index) {
  const a = g.json.accessors[index], view = g.json.bufferViews[a.bufferView];
  const T = COMPONENTS[a.componentType], n = WIDTH[a.type], size = n * T.BYTES_PER_ELEMENT;
  const stride = view.byteStride || size, start = (view.byteOffset || 0) + (a.byteOffset || 0);
  const raw = new Uint8Array(a.count * size);
  if (stride === size) raw.set(g.bin.subarray(start, start + raw.length));
  else for (let k = 0; k < a.count; k++)
    raw.set(g.bin.subarray(start + k * stride, start + k * stride + size), k * size);
  const out = new T(raw.buffer);
  if (!a.normalized || T === Float32Array) return out;
  const max = Math.pow(2, 8 * T.BYTES_PER_ELEMENT) - 1;
  return Float32Array.from(out, (v) => v / max);
}

// Column-major 4x4 matrices.
function mul(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    o[c * 4 + r] = s;
  }
  return o;
}
function fromTrs(t, q, s) {
  const [x, y, z, w] = q, [sx, sy, sz] = s;
  return new Float32Array([
    (1 - 2 * (y * y + z * z)) * sx, 2 * (x * y + z * w) * sx, 2 * (x * z - y * w) * sx, 0,
    2 * (x * y - z * w) * sy, (1 - 2 * (x * x + z * z)) * sy, 2 * (y * z + x * w) * sy, 0,
    2 * (x * z + y * w) * sz, 2 * (y * z - x * w) * sz, (1 - 2 * (x * x + y * y)) * sz, 0,
    t[0], t[1], t[2], 1]);
}
function translation(x, y, z) { return fromTrs([x, y, z], [0, 0, 0, 1], [1, 1, 1]); }
function rotation(axis, angle) {
  const h = angle / 2, s = Math.sin(h);
  return fromTrs([0, 0, 0], [axis[0] * s, axis[1] * s, axis[2] * s, Math.cos(h)], [1, 1, 1]);
}
function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2);
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0,
    0, 0, (far + near) / (near - far), -1, 0, 0, 2 * far * near / (near - far), 0]);
}
function apply(m, p) {
  return [0, 1, 2].map((r) => m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r]);
}
function normalMatrix(m) {
  // Upper 3x3; the shader renormalises (glTF node transforms here are rigid or uniformly scaled).
  return new Float32Array([m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]]);
}
const toDisplay = (c) => Math.pow(Math.max(0, Math.min(1, c)), 1 / 2.2);

const VS = 'attribute vec3 aPos; attribute vec3 aNrm; attribute vec2 aUv; attribute vec4 aCol;' +
  'uniform mat4 uMvp; uniform mat3 uNrm; uniform float uPointSize;' +
  'varying vec3 vNrm; varying vec2 vUv; varying vec4 vCol;' +
  'void main() { gl_Position = uMvp * vec4(aPos, 1.0); vNrm = uNrm * aNrm; vUv = aUv;' +
  ' vCol = aCol; gl_PointSize = uPointSize; }';
const FS = 'precision mediump float; uniform sampler2D uTex; uniform vec4 uColor;' +
  'uniform float uLit; uniform float uTextured; uniform float uRound;' +
  'varying vec3 vNrm; varying vec2 vUv; varying vec4 vCol;' +
  'void main() { if (uRound > 0.5 && length(gl_PointCoord - 0.5) > 0.5) discard;' +
  ' vec4 c = uColor * vCol; if (uTextured > 0.5) c *= texture2D(uTex, vUv);' +
  ' if (uLit > 0.5) { c.rgb *= 0.3 + 0.7 * abs(normalize(vNrm).z); }' +
  ' gl_FragColor = vec4(c.rgb, 1.0); }';

function program(gl) {
  const shader = (type, src) => {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  };
  const p = gl.createProgram();
  gl.attachShader(p, shader(gl.VERTEX_SHADER, VS));
  gl.attachShader(p, shader(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const loc = {};
  for (const a of ['aPos', 'aNrm', 'aUv', 'aCol']) loc[a] = gl.getAttribLocation(p, a);
  for (const u of ['uMvp', 'uNrm', 'uPointSize', 'uTex', 'uColor', 'uLit', 'uTextured', 'uRound'])
    loc[u] = gl.getUniformLocation(p, u);
  return { p, loc };
}

// Smooth normals of an indexed triangle list, for primitives without NORMAL.
function vertexNormals(pos, idx) {
  const n = new Float32Array(pos.length);
  for (let i = 0; i + 2 < idx.length; i += 3) {
    const [a, b, c] = [idx[i] * 3, idx[i + 1] * 3, idx[i + 2] * 3];
    const u = [0, 1, 2].map((k) => pos[b + k] - pos[a + k]);
    const v = [0, 1, 2].map((k) => pos[c + k] - pos[a + k]);
    const f = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    for (const o of [a, b, c]) for (let k = 0; k < 3; k++) n[o + k] += f[k];
  }
  return n;
}

async function main() {
  const g = parseGlb(await glbBytes(root.dataset.glb));
  const J = g.json;
  const gl2 = canvas.getContext('webgl2', { preserveDrawingBuffer: true, antialias: true });
  const gl = gl2 || canvas.getContext('webgl', { preserveDrawingBuffer: true, antialias: true });
  if (!gl) throw new Error('this browser has no WebGL');
  const uint32 = gl2 || gl.getExtension('OES_element_index_uint');
  const prog = program(gl);

  const buffer = (data, target) => {
    const b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, data, gl.STATIC_DRAW);
    return b;
  };
  const cache = {};
  const attribute = (i) => cache[i] || (cache[i] = buffer(accessor(g, i), gl.ARRAY_BUFFER));

  // Textures: a grey texel until the image is decoded.
  const textures = (J.textures || []).map(() => {
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, 1, 1, 0, gl.RGBA, gl.UNSIGNED_BYTE,
      new Uint8Array([200, 200, 200, 255]));
    return t;
  });
  const decodeImage = async (img) => {
    const v = J.bufferViews[img.bufferView], off = v.byteOffset || 0;
    const blob = new Blob([g.bin.subarray(off, off + v.byteLength)], { type: img.mimeType });
    if (window.createImageBitmap) return createImageBitmap(blob);
    const el = new Image();
    el.src = URL.createObjectURL(blob);
    await el.decode();
    return el;
  };
  const decoded = (J.images || []).map((img) => decodeImage(img));
  (J.textures || []).forEach((tex, i) => {
    decoded[tex.source].then((bitmap) => {
      const s = (J.samplers || [])[tex.sampler] || {};
      const nearest = s.magFilter === 9728;
      gl.bindTexture(gl.TEXTURE_2D, textures[i]);
      gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
      const filter = nearest ? gl.NEAREST : gl.LINEAR;
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, filter);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, filter);
      // WebGL 1 cannot repeat non-power-of-two textures; sherd's GLBs clamp anyway.
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl2 ? (s.wrapS || gl.REPEAT) : gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl2 ? (s.wrapT || gl.REPEAT) : gl.CLAMP_TO_EDGE);
      redraw();
    }).catch((e) => say('Texture ' + i + ' not shown: ' + e.message));
  });

  // Walk the default scene: draw items, the toggle group (top-level node) of each, bounds.
  const items = [], groups = [];
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  let viewNode = null;
  const scene = (J.scenes || [])[J.scene || 0] || { nodes: [] };
  const visit = (ni, parent, group, depth) => {
    const node = J.nodes[ni];
    if (depth > 64) throw new Error('node hierarchy too deep');
    const local = node.matrix ? new Float32Array(node.matrix)
      : fromTrs(node.translation || [0, 0, 0], node.rotation || [0, 0, 0, 1], node.scale || [1, 1, 1]);
    const world = mul(parent, local);
    if (node.camera !== undefined && !viewNode) viewNode = world;
    if (node.mesh !== undefined) {
      let lines = null;
      for (const prim of J.meshes[node.mesh].primitives) {
        const mode = prim.mode === undefined ? 4 : prim.mode;
        const at = prim.attributes, item = { prim, world, group, mode };
        item.pos = attribute(at.POSITION);
        item.count = J.accessors[at.POSITION].count;
        if (mode === 4) {
          const idx = prim.indices !== undefined ? accessor(g, prim.indices) : null;
          if (idx && idx instanceof Uint32Array && !uint32) throw new Error('32-bit indices unsupported');
          if (idx) { item.idx = buffer(idx, gl.ELEMENT_ARRAY_BUFFER); item.count = idx.length; }
          item.idxType = idx instanceof Uint32Array ? gl.UNSIGNED_INT
            : idx instanceof Uint16Array ? gl.UNSIGNED_SHORT : gl.UNSIGNED_BYTE;
          item.nrm = at.NORMAL !== undefined ? attribute(at.NORMAL)
            : buffer(vertexNormals(accessor(g, at.POSITION),
              idx || Uint32Array.from({ length: item.count }, (_, k) => k)), gl.ARRAY_BUFFER);
          item.uv = [0, 1, 2, 3].map((k) => at['TEXCOORD_' + k] !== undefined
            ? attribute(at['TEXCOORD_' + k]) : null);
          item.col = at.COLOR_0 !== undefined ? attribute(at.COLOR_0) : null;
          item.colSize = at.COLOR_0 !== undefined && J.accessors[at.COLOR_0].type === 'VEC3' ? 3 : 4;
          const a = J.accessors[at.POSITION];
          if (a.min && a.max) for (let c = 0; c < 8; c++) {
            const p = apply(world, [0, 1, 2].map((k) => ((c >> k) & 1 ? a.max : a.min)[k]));
            for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
          }
          if (group !== null) groups[group].hasSurface = true;
        } else if (lines === null) {
          lines = prim.material;
        }
        items.push(item);
      }
      if (lines !== null) {
        // A dot at the node's origin: the target itself, or the camera centre.
        const origin = apply(world, [0, 0, 0]);
        items.push({ mode: 0, world: new Float32Array([1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]),
          pos: buffer(new Float32Array(origin), gl.ARRAY_BUFFER), count: 1, group,
          prim: { material: lines } });
        if (group !== null && groups[group].color === undefined) groups[group].color = lines;
      }
    }
    for (const c of node.children || []) visit(c, world, group, depth + 1);
  };
  const identity = translation(0, 0, 0);
  for (const ni of scene.nodes) {
    groups.push({ name: J.nodes[ni].name || 'node ' + ni, shown: true });
    visit(ni, identity, groups.length - 1, 0);
  }
  if (!(lo[0] <= hi[0])) throw new Error('the model has no triangles');

  // Toggles: variants (radio) and the top-level nodes without a surface (checkboxes).
  const variants = ((J.extensions || {}).KHR_materials_variants || {}).variants || [];
  let variant = variants.findIndex((v) => v.name === root.dataset.variant);
  const radio = 'sv-variant-' + Math.random().toString(36).slice(2);
  variants.forEach((v, i) => {
    const label = document.createElement('label'), input = document.createElement('input');
    input.type = 'radio';
    input.name = radio;
    input.checked = i === (variant < 0 ? 0 : variant);
    input.onchange = () => { variant = i; redraw(); };
    label.append(input, ' ' + v.name);
    controls.append(label);
  });
  groups.forEach((gr) => {
    if (gr.hasSurface) return;
    const label = document.createElement('label'), input = document.createElement('input');
    input.type = 'checkbox';
    input.checked = true;
    input.onchange = () => { gr.shown = input.checked; redraw(); };
    const swatch = document.createElement('span');
    const mat = (J.materials || [])[gr.color] || {};
    const f = (mat.pbrMetallicRoughness || {}).baseColorFactor || [0.5, 0.5, 0.5, 1];
    swatch.textContent = ' \u25CF ';
    swatch.style.color = 'rgb(' + f.slice(0, 3).map((c) => Math.round(255 * toDisplay(c))).join(',') + ')';
    label.append(input, swatch, gr.name);
    controls.append(label);
  });

  const materialOf = (prim) => {
    const maps = ((prim.extensions || {}).KHR_materials_variants || {}).mappings || [];
    const m = maps.find((mp) => variant >= 0 && mp.variants.includes(variant));
    return m ? m.material : prim.material;
  };

  // The view: orbit around the bounding box centre, first through the glTF camera if any.
  const centre = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
  const radius = Math.max(1e-9, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
  const fovy = 0.7;
  const start = () => {
    let r = identity;
    if (viewNode) {
      // The inverse of the camera node's rotation (columns normalised against scale).
      const c = [0, 4, 8].map((o) => Math.hypot(viewNode[o], viewNode[o + 1], viewNode[o + 2]));
      r = new Float32Array(16);
      for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) r[j * 4 + i] = viewNode[i * 4 + j] / c[i];
      r[15] = 1;
    } else {
      r = mul(rotation([1, 0, 0], 0.35), rotation([0, 1, 0], -0.5));
    }
    return { rot: r, dist: 1.15 * radius / Math.sin(fovy / 2) };
  };
  let view = start();

  gl.enable(gl.DEPTH_TEST);
  gl.clearColor(0.93, 0.93, 0.93, 1);
  function draw() {
    const w = Math.max(1, Math.round(canvas.clientWidth * (window.devicePixelRatio || 1))) || 800;
    const h = Math.max(1, Math.round(canvas.clientHeight * (window.devicePixelRatio || 1))) || 600;
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    const v = mul(translation(0, 0, -view.dist),
      mul(view.rot, translation(-centre[0], -centre[1], -centre[2])));
    const proj = perspective(fovy, canvas.width / canvas.height, view.dist * 0.01, view.dist * 100);
    const L = prog.loc;
    gl.useProgram(prog.p);
    // Triangles, then lines, then dots; the surface is pushed back so that markers on it show.
    for (const mode of [4, 1, 0]) for (const it of items) {
      if (it.mode !== mode || (it.group !== null && !groups[it.group].shown)) continue;
      const mv = mul(v, it.world);
      gl.uniformMatrix4fv(L.uMvp, false, mul(proj, mv));
      gl.uniformMatrix3fv(L.uNrm, false, normalMatrix(mv));
      const mat = (J.materials || [])[mode === 4 ? materialOf(it.prim) : it.prim.material] || {};
      const pbr = mat.pbrMetallicRoughness || {};
      const f = pbr.baseColorFactor || [1, 1, 1, 1];
      gl.uniform4f(L.uColor, toDisplay(f[0]), toDisplay(f[1]), toDisplay(f[2]), 1);
      const unlit = mode !== 4 || !!(mat.extensions || {}).KHR_materials_unlit;
      gl.uniform1f(L.uLit, unlit ? 0 : 1);
      gl.uniform1f(L.uRound, mode === 0 ? 1 : 0);
      gl.uniform1f(L.uPointSize, 9 * (window.devicePixelRatio || 1));
      const tex = pbr.baseColorTexture;
      const uv = tex && it.uv ? it.uv[tex.texCoord || 0] : null;
      gl.uniform1f(L.uTextured, uv ? 1 : 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, it.pos);
      gl.enableVertexAttribArray(L.aPos);
      gl.vertexAttribPointer(L.aPos, 3, gl.FLOAT, false, 0, 0);
      const bind = (loc, buf, size, fallback) => {
        if (loc < 0) return;
        if (buf) {
          gl.bindBuffer(gl.ARRAY_BUFFER, buf);
          gl.enableVertexAttribArray(loc);
          gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
        } else {
          gl.disableVertexAttribArray(loc);
          gl.vertexAttrib4f(loc, ...fallback);
        }
      };
      bind(L.aNrm, it.nrm, 3, [0, 0, 1, 0]);
      bind(L.aUv, uv, 2, [0, 0, 0, 0]);
      bind(L.aCol, it.col, it.colSize, [1, 1, 1, 1]);
      if (uv) {
        gl.activeTexture(gl.TEXTURE0);
        gl.bindTexture(gl.TEXTURE_2D, textures[tex.index]);
        gl.uniform1i(L.uTex, 0);
      }
      if (mode === 4) {
        gl.enable(gl.POLYGON_OFFSET_FILL);
        gl.polygonOffset(2, 2);
        if (it.idx) {
          gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, it.idx);
          gl.drawElements(gl.TRIANGLES, it.count, it.idxType, 0);
        } else gl.drawArrays(gl.TRIANGLES, 0, it.count);
        gl.disable(gl.POLYGON_OFFSET_FILL);
      } else gl.drawArrays(mode === 1 ? gl.LINES : gl.POINTS, 0, it.count);
    }
  }
  let pending = false;
  function redraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; draw(); });
  }

  // Drag to orbit (about the screen axes), wheel to zoom, double click to reset.
  let last = null;
  canvas.addEventListener('pointerdown', (e) => { last = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointerup', () => { last = null; });
  canvas.addEventListener('pointermove', (e) => {
    if (!last) return;
    const dx = e.clientX - last[0], dy = e.clientY - last[1];
    last = [e.clientX, e.clientY];
    view.rot = mul(rotation([0, 1, 0], dx * 0.01), mul(rotation([1, 0, 0], dy * 0.01), view.rot));
    redraw();
  });
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    view.dist *= Math.exp(Math.max(-1, Math.min(1, e.deltaY * 0.001)));
    redraw();
  }, { passive: false });
  canvas.addEventListener('dblclick', () => { view = start(); redraw(); });
  draw();
  say('Drag to turn, wheel to zoom, double click to reset. ' + items.filter((i) => i.mode === 4).length +
    ' surface primitive(s), ' + (J.textures || []).length + ' texture(s).');
}
main().catch((e) => say('Cannot show the model: ' + e.message));
})();
"#;

#[cfg(test)]
mod tests {
    use std::path::Path;

    use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
    use serde_json::json;
    use sherd_raster::io::{
        approach_rotation, encode_enriched_glb, EnrichedGlb, GltfCamera, HsiLayer, HsiOverlay,
        LayerSampling, Marker, MarkerGroup,
    };
    use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3, Texture};

    use super::{enriched_viewer_html, glb_data_uri, viewer_html};

    #[test]
    fn fragment_has_no_external_resources_and_escapes_the_url() {
        let html = enriched_viewer_html("model.glb");
        for bad in [
            "http://",
            "https://",
            "//cdn",
            "<script src",
            "<link",
            "import ",
        ] {
            assert!(!html.contains(bad), "found {bad}");
        }
        assert!(html.contains("data-glb=\"model.glb\""));
        assert!(enriched_viewer_html("a\"b<c").contains("data-glb=\"a&quot;b&lt;c\""));
        assert!(glb_data_uri(b"glTF").starts_with("data:model/gltf-binary;base64,Z2xURg=="));
    }

    /// A textured UV sphere of radius 1 at the origin.
    fn sphere() -> Mesh {
        let (nu, nv) = (32usize, 16usize);
        let mut m = Mesh::default();
        for j in 0..=nv {
            for i in 0..=nu {
                let (u, v) = (i as f32 / nu as f32, j as f32 / nv as f32);
                let (theta, phi) = (u * std::f32::consts::TAU, v * std::f32::consts::PI);
                let n = Vector3::new(phi.sin() * theta.cos(), phi.cos(), phi.sin() * theta.sin());
                m.positions.push(Point3::from(n));
                m.normals.push(n);
                m.uvs.push(Vector2::new(u, v));
            }
        }
        let row = nu as u32 + 1;
        for j in 0..nv as u32 {
            for i in 0..nu as u32 {
                let a = j * row + i;
                m.faces.push([a, a + row, a + 1]);
                m.faces.push([a + 1, a + row, a + row + 1]);
            }
        }
        // Green and yellow checks: neither red nor blue, the colours of the cluster layer.
        let (w, h) = (64u32, 32u32);
        let rgba = (0..w * h)
            .flat_map(|p| {
                if (p % w / 8 + p / w / 8) % 2 == 0 {
                    [40, 170, 60, 255]
                } else {
                    [220, 210, 60, 255]
                }
            })
            .collect();
        m.texture = Some(Texture {
            width: w,
            height: h,
            rgba,
        });
        m
    }

    /// The sphere with an HSI camera on +z, a cluster layer (left red, right blue), a
    /// pseudo-RGB layer and a few targets.
    fn enriched_sphere() -> Vec<u8> {
        let mesh = sphere();
        let (w, h) = (48u32, 36u32);
        let camera =
            Camera::new(CameraModelId::Pinhole, w, h, vec![40.0, 40.0, 24.0, 18.0]).unwrap();
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let centre = Vector3::new(0.0, 0.0, 4.0);
        let cam_from_world = Rigid3::new(rotation, -(rotation * centre));
        let pixel_of_vertex = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .map(|(p, n)| {
                let p = p.cast::<f64>();
                let towards_camera = (Point3::from(centre) - p).dot(&n.cast::<f64>()) > 0.0;
                let px = camera.project(&cam_from_world.transform_point(&p).coords)?;
                towards_camera.then_some([px.x as f32, px.y as f32])
            })
            .collect();
        let layer = |name: &str, f: &dyn Fn(u32, u32) -> [u8; 4], sampling| HsiLayer {
            name: name.into(),
            image: Texture {
                width: w,
                height: h,
                rgba: (0..w * h).flat_map(|p| f(p % w, p / w)).collect(),
            },
            sampling,
        };
        let clusters = layer(
            "HSI clusters",
            &|x, _| {
                if x < w / 2 {
                    [230, 30, 30, 255]
                } else {
                    [30, 30, 230, 255]
                }
            },
            LayerSampling::Nearest,
        );
        let pseudo = layer(
            "HSI pseudo-RGB",
            &|x, y| [(x * 5) as u8, (y * 7) as u8, 128, 255],
            LayerSampling::Linear,
        );
        let marker = |name: &str, p: [f64; 3]| Marker {
            name: name.into(),
            translation: p,
            rotation: approach_rotation(-Vector3::from(p)),
            extras: Some(json!({"kind": name})),
        };
        let e = EnrichedGlb {
            hsi: Some(HsiOverlay {
                width: w,
                height: h,
                pixel_of_vertex,
                layers: vec![clusters, pseudo],
                cluster_of_vertex: vec![],
            }),
            camera: Some(GltfCamera {
                name: "HSI camera".into(),
                camera,
                cam_from_world,
                frustum_depth: Some(3.0),
                extras: None,
            }),
            marker_groups: vec![
                MarkerGroup {
                    name: "pXRF targets".into(),
                    color: [0.9, 0.1, 0.1],
                    size: Some(0.3),
                    footprint_half_width: Some(0.1),
                    extras: None,
                    markers: vec![marker("pXRF", [0.6, 0.0, 0.8])],
                },
                MarkerGroup {
                    name: "Raman targets".into(),
                    color: [0.1, 0.1, 0.9],
                    size: Some(0.3),
                    footprint_half_width: None,
                    extras: None,
                    markers: vec![marker("Raman", [-0.6, 0.0, 0.8])],
                },
            ],
            ..EnrichedGlb::new(&mesh)
        };
        encode_enriched_glb(&e).unwrap()
    }

    /// Headless Chromium screenshot of `html` (None when Chromium is absent).
    fn screenshot(html: &str, dir: &Path, name: &str) -> Option<image::RgbImage> {
        let chromium = Path::new("/usr/bin/chromium");
        if !chromium.is_file() {
            eprintln!(
                "skipping the viewer screenshot: /usr/bin/chromium is absent (apt-get install chromium)"
            );
            return None;
        }
        let page = dir.join(format!("{name}.html"));
        std::fs::write(&page, html).unwrap();
        let shot = dir.join(format!("{name}.png"));
        let status = std::process::Command::new(chromium)
            .args([
                "--headless",
                "--no-sandbox",
                "--hide-scrollbars",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--window-size=820,760",
                "--virtual-time-budget=5000",
            ])
            .arg(format!(
                "--user-data-dir={}",
                dir.join(format!("{name}-profile")).display()
            ))
            .arg(format!("--screenshot={}", shot.display()))
            .arg(format!("file://{}", page.display()))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "chromium failed: {status}");
        Some(image::open(&shot).unwrap().to_rgb8())
    }

    /// Share of pixels in the centre 120x120 of the canvas (at (8, 8), 800x600 CSS px) for
    /// which `pred` holds.
    fn centre_share(img: &image::RgbImage, pred: impl Fn([u32; 3]) -> bool) -> f64 {
        let (cx, cy) = (8 + 400, 8 + 300);
        let mut hits = 0;
        for y in cy - 60..cy + 60 {
            for x in cx - 60..cx + 60 {
                hits += pred(img.get_pixel(x, y).0.map(u32::from)) as u32;
            }
        }
        f64::from(hits) / (120.0 * 120.0)
    }

    #[test]
    fn headless_chromium_draws_the_mesh_and_switches_to_the_cluster_variant() {
        let dir = tempfile::tempdir().unwrap();
        let uri = glb_data_uri(&enriched_sphere());
        let page = |variant: Option<&str>| {
            format!(
                "<!DOCTYPE html><html><head><meta charset=\"utf-8\"></head>\
                 <body style=\"margin:8px;background:#fff\">{}</body></html>",
                viewer_html(&uri, variant)
            )
        };
        let Some(photo) = screenshot(&page(None), dir.path(), "photo") else {
            return;
        };
        // WebGL clears the canvas to (237, 237, 237); its CSS background is (248, 248, 248), so
        // this grey in a corner shows that WebGL ran.
        let background = |p: [u8; 3]| p.iter().all(|&c| (232..=242).contains(&c));
        let corner = photo.get_pixel(8 + 5, 8 + 5).0;
        assert!(background(corner), "canvas corner {corner:?}: no WebGL?");
        let drawn = centre_share(&photo, |p| !background(p.map(|c| c as u8)));
        assert!(drawn > 0.9, "only {drawn} of the centre drawn");
        // The photo texture: greens and yellows (red < green), no cluster colours.
        let greenish = centre_share(&photo, |p| p[1] > p[0] && p[1] > p[2]);
        assert!(greenish > 0.4, "photo texture not shown ({greenish})");

        let clusters = screenshot(&page(Some("HSI clusters")), dir.path(), "clusters").unwrap();
        let red = centre_share(&clusters, |p| p[0] > 2 * p[1] && p[0] > 2 * p[2]);
        let blue = centre_share(&clusters, |p| p[2] > 2 * p[0] && p[2] > 2 * p[1]);
        assert!(red > 0.2 && blue > 0.2, "red {red}, blue {blue}");
    }
}
