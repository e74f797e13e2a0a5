// kinid's scene viewer: a small WebGL renderer for report.html and `kinid view`.
// It reads the scene from the JSON script element "kinid-scene" and never builds
// markup from names: every name goes in through textContent.
(function () {
  "use strict";
  const scene = JSON.parse(document.getElementById("kinid-scene").textContent);
  const VERDICT = { determined: [0.1, 0.55, 0.2], poorly: [0.95, 0.6, 0.05], not: [0.85, 0.1, 0.1], unknown: [0.4, 0.4, 0.9] };
  const START = [0.55, 0.55, 0.6];
  const f32 = (b64) => {
    if (!b64) return new Float32Array(0);
    const bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  };
  const u32 = (b64) => new Uint32Array(f32(b64).buffer);
  const F = scene.frames, B = scene.bodies.length, L = scene.lines.length;
  const T = scene.tracked.length;
  const time = f32(scene.time), poses = f32(scene.poses);
  const lineIdent = f32(scene.line_ident), lineStart = f32(scene.line_start);
  const measured = f32(scene.measured), predicted = f32(scene.predicted);
  const predictedStart = f32(scene.predicted_start), residual = f32(scene.residual_mm || "");
  const size = scene.size || 1;
  const el = (id) => document.getElementById(id);
  const canvas = el("kv-canvas");
  const state = { frame: 0, playing: false, speed: 1, drawn: false, magnify: 100, unc: 1 };
  window.kinidView = state;

  // ---- math -------------------------------------------------------------------------------
  const norm = (v) => { const n = Math.hypot(v[0], v[1], v[2]) || 1; return [v[0] / n, v[1] / n, v[2] / n]; };
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b, s) => [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]];
  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
    return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0];
  }
  function lookAt(eye, target, up) {
    const z = norm(sub(eye, target)), x = norm(cross(up, z)), y = cross(z, x);
    const d = (a) => -(a[0] * eye[0] + a[1] * eye[1] + a[2] * eye[2]);
    return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, d(x), d(y), d(z), 1];
  }
  function mul(a, b) {
    const o = new Array(16);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
      let s = 0; for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k]; o[c * 4 + r] = s;
    }
    return o;
  }
  // row-major [R | t] (12) → column-major 4x4
  const affine = (p, o) => [p[o], p[o + 4], p[o + 8], 0, p[o + 1], p[o + 5], p[o + 9], 0, p[o + 2], p[o + 6], p[o + 10], 0, p[o + 3], p[o + 7], p[o + 11], 1];
  const scaleM = (sx, sy, sz) => [sx, 0, 0, 0, 0, sy, 0, 0, 0, 0, sz, 0, 0, 0, 0, 1];

  // ---- GL ---------------------------------------------------------------------------------
  const gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true });
  if (!gl) { el("kv-status").textContent = "WebGL is not available in this browser: no 3D view."; return; }
  function program(vs, fs) {
    const p = gl.createProgram();
    for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
      const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); gl.attachShader(p, s);
    }
    gl.linkProgram(p); return p;
  }
  const lit = program(
    "attribute vec3 p; attribute vec3 n; uniform mat4 vp, m; varying vec3 vn;" +
    "void main(){ vn = mat3(m) * n; gl_Position = vp * m * vec4(p, 1.0); }",
    "precision mediump float; uniform vec4 c; varying vec3 vn;" +
    "void main(){ float l = 0.35 + 0.65 * abs(dot(normalize(vn), normalize(vec3(0.4, 0.3, 0.85))));" +
    " gl_FragColor = vec4(c.rgb * l, c.a); }");
  const flat = program(
    "attribute vec3 p; attribute vec4 c; uniform mat4 vp; uniform float ps; varying vec4 vc;" +
    "void main(){ vc = c; gl_PointSize = ps; gl_Position = vp * vec4(p, 1.0); }",
    "precision mediump float; varying vec4 vc; void main(){ gl_FragColor = vc; }");
  function flatNormals(pos, idx) {
    const n = idx ? idx.length : pos.length / 3, P = new Float32Array(n * 3), N = new Float32Array(n * 3);
    for (let t = 0; t < n; t += 3) {
      const v = [0, 1, 2].map((k) => { const i = idx ? idx[t + k] : t + k; return [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]]; });
      const nn = norm(cross(sub(v[1], v[0]), sub(v[2], v[0])));
      for (let k = 0; k < 3; k++) { P.set(v[k], 3 * (t + k)); N.set(nn, 3 * (t + k)); }
    }
    const pb = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, pb); gl.bufferData(gl.ARRAY_BUFFER, P, gl.STATIC_DRAW);
    const nb = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, nb); gl.bufferData(gl.ARRAY_BUFFER, N, gl.STATIC_DRAW);
    return { pb, nb, count: n };
  }
  function revolve(profile, seg) { // profile: [[r, z]...] around z
    const pos = [];
    for (let i = 0; i < seg; i++) {
      const a0 = 2 * Math.PI * i / seg, a1 = 2 * Math.PI * (i + 1) / seg;
      for (let j = 0; j + 1 < profile.length; j++) {
        const [r0, z0] = profile[j], [r1, z1] = profile[j + 1];
        const q = [[r0, a0, z0], [r0, a1, z0], [r1, a1, z1], [r1, a0, z1]].map(([r, a, z]) => [r * Math.cos(a), r * Math.sin(a), z]);
        pos.push(...q[0], ...q[1], ...q[2], ...q[0], ...q[2], ...q[3]);
      }
    }
    return new Float32Array(pos);
  }
  const sphereProfile = Array.from({ length: 9 }, (_, i) => { const t = Math.PI * i / 8; return [Math.sin(t), -Math.cos(t)]; });
  const BOX = new Float32Array([-1,-1,-1,1,-1,-1,1,1,-1,-1,-1,-1,1,1,-1,-1,1,-1, -1,-1,1,1,1,1,1,-1,1,-1,-1,1,-1,1,1,1,1,1,
    -1,-1,-1,-1,1,-1,-1,1,1,-1,-1,-1,-1,1,1,-1,-1,1, 1,-1,-1,1,1,1,1,1,-1,1,-1,-1,1,-1,1,1,1,1,
    -1,-1,-1,-1,-1,1,1,-1,1,-1,-1,-1,1,-1,1,1,-1,-1, -1,1,-1,1,1,1,-1,1,1,-1,1,-1,1,1,-1,1,1,1]);
  const prims = {
    box: flatNormals(BOX), sphere: flatNormals(revolve(sphereProfile, 16)),
    cylinder: flatNormals(revolve([[0, -1], [1, -1], [1, 1], [0, 1]], 20)),
  };
  const meshes = (scene.meshes || []).map((m) => flatNormals(f32(m.positions), u32(m.indices)));
  const bodyIndex = {}; scene.bodies.forEach((b, i) => { bodyIndex[b.name] = i; });
  const visuals = (scene.visuals || []).filter((v) => v.body in bodyIndex || v.body === "world");
  const dyn = { pb: gl.createBuffer(), cb: gl.createBuffer() };

  // ---- camera -----------------------------------------------------------------------------
  const cam = { yaw: -0.9, pitch: 0.45, dist: 1.1 * size, target: [0, 0, 0] };
  { // centre on the bodies in the first frame
    let c = [0, 0, 0], n = 0;
    for (let b = 0; b < B; b++) { const o = b * 12; const p = [poses[o + 3], poses[o + 7], poses[o + 11]]; if (p.every(isFinite)) { c = add(c, p, 1); n++; } }
    if (n) cam.target = c.map((v) => v / n);
  }
  let drag = null;
  canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 }; e.preventDefault(); });
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  window.addEventListener("mouseup", () => { drag = null; });
  window.addEventListener("mousemove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y; drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const fwd = eyeDir(), right = norm(cross(fwd, [0, 0, 1])), up = cross(right, fwd), s = cam.dist / 500;
      cam.target = add(add(cam.target, right, -dx * s), up, dy * s);
    } else { cam.yaw -= dx * 0.01; cam.pitch = Math.max(-1.5, Math.min(1.5, cam.pitch + dy * 0.01)); }
    requestDraw();
  });
  canvas.addEventListener("wheel", (e) => { cam.dist *= Math.exp(e.deltaY * 0.001); e.preventDefault(); requestDraw(); }, { passive: false });
  function eyeDir() { return [-Math.cos(cam.pitch) * Math.cos(cam.yaw), -Math.cos(cam.pitch) * Math.sin(cam.yaw), -Math.sin(cam.pitch)]; }

  // ---- drawing ----------------------------------------------------------------------------
  const show = (id) => { const box = el(id); return !box || box.checked; };
  function residualColour(mm) {
    const t = Math.min(1, mm / Math.max(scene.residual_max_mm || 1, 1e-9));
    return [t, 0.8 * (1 - t) + 0.1, 0.1, 1];
  }
  function drawScene() {
    state.pending = false;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, w, h); gl.clearColor(0.97, 0.97, 0.98, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT); gl.enable(gl.DEPTH_TEST);
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    const eye = add(cam.target, eyeDir(), -cam.dist);
    const vp = mul(perspective(0.8, w / Math.max(h, 1), cam.dist / 100, cam.dist * 100), lookAt(eye, cam.target, [0, 0, 1]));
    const f = state.frame;
    if (show("kv-model")) drawVisuals(vp, f);
    const lines = [], tris = [], points = [];
    const seg = (a, b, c) => { lines.push(...a, ...c, ...b, ...c); };
    const bodyPos = (b) => { const o = (f * B + b) * 12; return [poses[o + 3], poses[o + 7], poses[o + 11]]; };
    for (let b = 0; b < B; b++) { // bones and small frames
      const p = bodyPos(b), par = scene.bodies[b].parent;
      if (par >= 0) seg(bodyPos(par), p, [0.3, 0.3, 0.3, 1]);
      if (show("kv-frames")) {
        const o = (f * B + b) * 12, s = 0.04 * size;
        for (let k = 0; k < 3; k++) seg(p, add(p, [poses[o + k], poses[o + 4 + k], poses[o + 8 + k]], s), [k === 0 ? 0.9 : 0.1, k === 1 ? 0.8 : 0.1, k === 2 ? 0.9 : 0.1, 1]);
      }
    }
    const half = 0.12 * size;
    for (let l = 0; l < L; l++) {
      const o = (f * L + l) * 6, info = scene.lines[l], col = VERDICT[info.class] || VERDICT.unknown;
      const p = [lineIdent[o], lineIdent[o + 1], lineIdent[o + 2]], a = [lineIdent[o + 3], lineIdent[o + 4], lineIdent[o + 5]];
      const sp = [lineStart[o], lineStart[o + 1], lineStart[o + 2]], sa = [lineStart[o + 3], lineStart[o + 4], lineStart[o + 5]];
      if (show("kv-start") && sp.every(isFinite)) {
        for (let k = -6; k < 6; k += 2) seg(add(sp, sa, half * k / 6), add(sp, sa, half * (k + 1) / 6), [...START, 1]);
      }
      if (!show("kv-ident")) continue;
      seg(add(p, a, -half), add(p, a, half), [...col, 1]);
      points.push(...p, ...col, 1);
      if (show("kv-unc")) uncertainty(tris, p, a, info, half, col);
    }
    if (show("kv-data")) for (let t = 0; t < T; t++) {
      const o = (f * T + t) * 3, m = [measured[o], measured[o + 1], measured[o + 2]], q = [predicted[o], predicted[o + 1], predicted[o + 2]];
      if (!m.every(isFinite)) continue;
      const r = residual[f * T + t];
      points.push(...m, 0.1, 0.1, 0.1, 1);
      if (q.every(isFinite)) { points.push(...q, ...residualColour(r)); seg(m, q, residualColour(r)); }
    }
    if (show("kv-arrows")) arrows(lines, f);
    flatDraw(vp, lines, gl.LINES, 1);
    gl.depthMask(false); flatDraw(vp, tris, gl.TRIANGLES, 1); gl.depthMask(true);
    flatDraw(vp, points, gl.POINTS, 7);
    state.drawn = true;
  }
  function uncertainty(tris, p, a, info, half, col) {
    const u = Math.abs(a[0]) < 0.9 ? norm(cross(a, [1, 0, 0])) : norm(cross(a, [0, 1, 0])), v = cross(a, u);
    const c = [...col, 0.22], seg = 16;
    const ring = (centre, r) => Array.from({ length: seg + 1 }, (_, i) => { const t = 2 * Math.PI * i / seg; return add(add(centre, u, r * Math.cos(t)), v, r * Math.sin(t)); });
    if (info.axis_std_deg != null) { // cone of the axis std about the line, both ways
      const r = half * Math.tan(Math.min(80, info.axis_std_deg * state.unc) * Math.PI / 180);
      for (const s of [1, -1]) {
        const rim = ring(add(p, a, s * half), r);
        for (let i = 0; i < seg; i++) tris.push(...p, ...c, ...rim[i], ...c, ...rim[i + 1], ...c);
      }
    }
    if (info.line_std_mm != null) { // tube of the line std
      const r = info.line_std_mm * 1e-3 * state.unc, r0 = ring(add(p, a, -half), r), r1 = ring(add(p, a, half), r);
      for (let i = 0; i < seg; i++) tris.push(...r0[i], ...c, ...r1[i], ...c, ...r1[i + 1], ...c, ...r0[i], ...c, ...r1[i + 1], ...c, ...r0[i + 1], ...c);
    }
  }
  function arrows(lines, current) { // every pose's residual, before (start) and after, magnified
    const k = state.magnify;
    for (let f = 0; f < F; f++) for (let t = 0; t < T; t++) {
      const o = (f * T + t) * 3, m = [measured[o], measured[o + 1], measured[o + 2]];
      if (!m.every(isFinite)) continue;
      const alpha = f === current ? 1 : 0.45;
      for (const [arr, col] of [[predictedStart, [0.85, 0.3, 0.1, alpha]], [predicted, [0.1, 0.3, 0.85, alpha]]]) {
        const q = [arr[o], arr[o + 1], arr[o + 2]];
        if (q.every(isFinite)) { const e = add(m, sub(q, m), k); lines.push(...m, ...col, ...e, ...col); }
      }
    }
  }
  function flatDraw(vp, data, mode, ps) {
    if (!data.length) return;
    gl.useProgram(flat);
    const arr = new Float32Array(data), stride = 28;
    gl.bindBuffer(gl.ARRAY_BUFFER, dyn.pb); gl.bufferData(gl.ARRAY_BUFFER, arr, gl.DYNAMIC_DRAW);
    const pl = gl.getAttribLocation(flat, "p"), cl = gl.getAttribLocation(flat, "c");
    gl.enableVertexAttribArray(pl); gl.vertexAttribPointer(pl, 3, gl.FLOAT, false, stride, 0);
    gl.enableVertexAttribArray(cl); gl.vertexAttribPointer(cl, 4, gl.FLOAT, false, stride, 12);
    gl.uniformMatrix4fv(gl.getUniformLocation(flat, "vp"), false, vp);
    gl.uniform1f(gl.getUniformLocation(flat, "ps"), ps);
    gl.drawArrays(mode, 0, arr.length / 7);
    gl.disableVertexAttribArray(cl);
  }
  function drawVisuals(vp, f) {
    gl.useProgram(lit);
    gl.uniformMatrix4fv(gl.getUniformLocation(lit, "vp"), false, vp);
    const pl = gl.getAttribLocation(lit, "p"), nl = gl.getAttribLocation(lit, "n");
    for (const v of visuals) {
      const b = bodyIndex[v.body];
      const bodyM = b === undefined ? scaleM(1, 1, 1) : affine(poses, (f * B + b) * 12);
      const m = mul(bodyM, affine(v.pose, 0)), s = v.size || [], parts = [];
      if (v.type === "mesh") parts.push([meshes[v.mesh], m]);
      else if (v.type === "box") parts.push([prims.box, mul(m, scaleM(s[0], s[1] ?? s[0], s[2] ?? s[0]))]);
      else if (v.type === "sphere") parts.push([prims.sphere, mul(m, scaleM(s[0], s[0], s[0]))]);
      else if (v.type === "ellipsoid") parts.push([prims.sphere, mul(m, scaleM(s[0], s[1] ?? s[0], s[2] ?? s[0]))]);
      else {
        const h = s[1] ?? s[0];
        parts.push([prims.cylinder, mul(m, scaleM(s[0], s[0], h))]);
        if (v.type === "capsule") for (const z of [-h, h]) parts.push([prims.sphere, mul(m, [s[0], 0, 0, 0, 0, s[0], 0, 0, 0, 0, s[0], 0, 0, 0, z, 1])]);
      }
      const c = v.rgba || [0.72, 0.74, 0.78, 1];
      gl.uniform4fv(gl.getUniformLocation(lit, "c"), [c[0], c[1], c[2], Math.min(c[3] ?? 1, 0.8)]);
      for (const [g, gm] of parts) {
        if (!g) continue;
        gl.uniformMatrix4fv(gl.getUniformLocation(lit, "m"), false, gm);
        gl.bindBuffer(gl.ARRAY_BUFFER, g.pb); gl.enableVertexAttribArray(pl); gl.vertexAttribPointer(pl, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, g.nb); gl.enableVertexAttribArray(nl); gl.vertexAttribPointer(nl, 3, gl.FLOAT, false, 0, 0);
        gl.drawArrays(gl.TRIANGLES, 0, g.count);
      }
    }
    gl.disableVertexAttribArray(nl);
  }
  function requestDraw() { if (!state.pending) { state.pending = true; requestAnimationFrame(drawScene); } }

  // ---- timeline, plots --------------------------------------------------------------------
  const slider = el("kv-slider"), label = el("kv-time");
  slider.max = String(Math.max(F - 1, 0));
  function setFrame(i) {
    state.frame = Math.max(0, Math.min(F - 1, Math.round(i)));
    slider.value = String(state.frame);
    label.textContent = `frame ${scene.frame_index[state.frame]} · t = ${time[state.frame].toFixed(2)} s`;
    drawPlot(); drawScene();
  }
  state.setFrame = setFrame;
  slider.addEventListener("input", () => setFrame(Number(slider.value)));
  el("kv-play").addEventListener("click", () => { state.playing = !state.playing; el("kv-play").textContent = state.playing ? "pause" : "play"; last = null; });
  el("kv-speed").addEventListener("change", (e) => { state.speed = Number(e.target.value); });
  el("kv-magnify").addEventListener("change", (e) => { state.magnify = Number(e.target.value); magnifyNote(); requestDraw(); });
  el("kv-unc-scale").addEventListener("change", (e) => { state.unc = Number(e.target.value); requestDraw(); });
  for (const box of document.querySelectorAll(".kv-layer")) box.addEventListener("change", requestDraw);
  function magnifyNote() { el("kv-scale-note").textContent = `arrows ×${state.magnify}: 1 mm of residual is drawn ${(state.magnify).toFixed(0)} mm long`; }
  let last = null, clock = 0;
  function tick(now) {
    if (state.playing && F > 1) {
      if (last !== null) {
        clock += (now - last) / 1000 * state.speed;
        let i = state.frame; while (i < F - 1 && time[i + 1] - time[0] <= clock) i++;
        if (i >= F - 1 && time[F - 1] - time[0] <= clock) { clock = 0; i = 0; }
        if (i !== state.frame) setFrame(i);
      } else clock = time[state.frame] - time[0];
      last = now;
    }
    requestAnimationFrame(tick);
  }
  const plot = el("kv-plot"), angles = scene.angles || { names: [], values: "" };
  const av = f32(angles.values), at = f32(angles.time), J = angles.names.length, N = J ? av.length / J : 0;
  const ticks = el("kv-ticks");
  function drawPlot() {
    if (!plot) return;
    const w = plot.width = plot.clientWidth, h = plot.height = plot.clientHeight, c = plot.getContext("2d");
    c.clearRect(0, 0, w, h);
    let lo = Infinity, hi = -Infinity;
    for (const v of av) if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    const t0 = at[0] ?? 0, t1 = at[N - 1] ?? 1, x = (t) => 40 + (w - 50) * (t - t0) / ((t1 - t0) || 1);
    const y = (v) => h - 18 - (h - 28) * (v - lo) / ((hi - lo) || 1);
    c.fillStyle = "#555"; c.font = "11px sans-serif";
    if (isFinite(lo)) { c.fillText(`${hi.toFixed(0)}°`, 2, 12); c.fillText(`${lo.toFixed(0)}°`, 2, h - 18); }
    c.fillText(`${t0.toFixed(1)} s`, 40, h - 4); c.fillText(`${t1.toFixed(1)} s`, w - 50, h - 4);
    for (let j = 0; j < J; j++) {
      c.strokeStyle = `hsl(${(j * 360) / Math.max(J, 1)}, 65%, 42%)`; c.beginPath();
      let pen = false;
      for (let i = 0; i < N; i++) {
        const v = av[i * J + j];
        if (!isFinite(v)) { pen = false; continue; }
        if (pen) c.lineTo(x(at[i]), y(v)); else c.moveTo(x(at[i]), y(v)); pen = true;
      }
      c.stroke();
    }
    c.strokeStyle = "#000"; c.beginPath(); c.moveTo(x(time[state.frame]), 0); c.lineTo(x(time[state.frame]), h - 16); c.stroke();
    plot.onclick = (e) => { const t = t0 + (e.offsetX - 40) / (w - 50) * (t1 - t0); let best = 0; for (let i = 0; i < F; i++) if (Math.abs(time[i] - t) < Math.abs(time[best] - t)) best = i; setFrame(best); };
  }
  if (ticks) { // outlier frames on the timeline
    const c = ticks.getContext("2d"); ticks.width = ticks.clientWidth; ticks.height = ticks.clientHeight;
    c.fillStyle = "#c00";
    for (const i of scene.flags.outlier) c.fillRect(ticks.width * i / Math.max(F - 1, 1), 0, 2, ticks.height);
  }
  const legend = el("kv-legend");
  if (legend) {
    const labels = scene.labels || {};
    const rows = labels.ident ? [[labels.ident, VERDICT.unknown], [labels.start || "start model's line (dashed)", START]]
      : [["identified line (colour: verdict)", VERDICT.determined], ["start model's line (dashed)", START], ["poorly determined", VERDICT.poorly], ["not determined", VERDICT.not]];
    for (const [text, col] of rows) {
      const item = document.createElement("span"); item.className = "kv-key";
      const dot = document.createElement("i"); dot.style.background = `rgb(${col.map((v) => Math.round(255 * v)).join(",")})`;
      item.append(dot, document.createTextNode(text)); legend.append(item);
    }
    if ((scene.missing_meshes || []).length) {
      const note = document.createElement("div"); note.className = "kv-warn";
      note.textContent = "meshes not drawn (bodies shown as frames): " + scene.missing_meshes.join(", ");
      legend.append(note);
    }
  }
  magnifyNote();
  window.addEventListener("resize", () => { drawPlot(); requestDraw(); });
  setFrame(0);
  requestAnimationFrame(tick);
})();
