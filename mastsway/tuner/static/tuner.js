// mastsway tune: sliders -> /api/simulate -> curves on <canvas>; refine, save, analysis (f, zeta, A; sensitivity).
// Values are in file units (kappa N mm/rad, c N mm s/rad); J mm^2; sway mm; time s.
"use strict";

const STEPS = 1000;                 // slider resolution
const tuner = window.tuner = {       // state (read by the browser tests)
  info: null, values: {}, start: {}, lastSim: null, lastKey: null, latencies: [], pending: null,
  current: null, inFlight: false, released: null, simCount: 0, sensitivity: null, simCharacteristics: null, refineOwner: false,
};

// ------------------------------------------------------------------ helpers --
const $ = (id) => document.getElementById(id);
const fmt = (v, p = 4) => (v === null || v === undefined || !isFinite(v)) ? "–"
  : (Math.abs(v) >= 1e5 || (Math.abs(v) < 1e-3 && v !== 0)) ? v.toExponential(p - 1).replace("e+", "e")
  : v.toPrecision(p);

// Same-origin requests carry the session cookie (set when the tokened URL was opened).
async function api(path, body) {
  const opts = body === undefined ? {credentials: "same-origin"} : {
    method: "POST", credentials: "same-origin", headers: {"Content-Type": "application/json"},
    body: JSON.stringify(body)};
  let resp;
  try { resp = await fetch(path, opts); }
  catch (e) { throw new Error("the tuner server does not answer (stopped?)"); }
  const data = await resp.json().catch(() => ({error: `HTTP ${resp.status}`}));
  if (!resp.ok) {
    const err = new Error(data.error || `HTTP ${resp.status}`);
    err.status = resp.status;
    throw err;
  }
  return data;
}

function banner(text, kind = "error") {
  const b = $("banner");
  if (!text) { b.classList.add("hidden"); return; }
  $("banner-text").textContent = text;
  b.classList.toggle("info", kind === "info");
  b.classList.remove("hidden");
}

// ------------------------------------------------------------------ sliders --
function toSlider(p, v) {
  const u = p.log ? Math.log(v / p.lower) / Math.log(p.upper / p.lower)
                  : (v - p.lower) / (p.upper - p.lower);
  return Math.round(Math.min(Math.max(u, 0), 1) * STEPS);
}
function fromSlider(p, i) {
  const u = i / STEPS;
  return p.log ? p.lower * Math.pow(p.upper / p.lower, u) : p.lower + (p.upper - p.lower) * u;
}

function buildSliders(params) {
  const box = $("sliders");
  box.innerHTML = "";
  const fixed = [];
  for (const p of params) {
    if (!p.free) { fixed.push(`${p.name} = ${fmt(p.value)} ${p.unit}`); continue; }
    tuner.values[p.name] = p.start;
    tuner.start[p.name] = p.start;
    const el = document.createElement("div");
    el.className = "slider";
    el.dataset.name = p.name;
    el.innerHTML = `
      <div class="head">
        <label class="name" for="range-${p.name}">${p.name}<span class="scale">${p.log ? "log" : "lin"} · ${p.unit}</span></label>
        <input type="text" id="box-${p.name}" spellcheck="false" aria-label="${p.name} value">
      </div>
      <input type="range" id="range-${p.name}" min="0" max="${STEPS}" step="1">
      <div class="bounds"><span>${fmt(p.lower)}</span><span>${fmt(p.upper)}</span></div>
      <div class="error hidden"></div>`;
    box.appendChild(el);
    const range = el.querySelector("input[type=range]"), text = el.querySelector("input[type=text]");
    range.addEventListener("input", () => {
      setValue(p, fromSlider(p, +range.value));
      requestSimulation();
    });
    range.addEventListener("change", () => {          // release of the slider
      tuner.released = performance.now();
      setValue(p, fromSlider(p, +range.value));
      requestSimulation();
    });
    const typed = () => {
      if (text.value === text.dataset.sent) return;
      text.dataset.sent = text.value;
      const v = Number(text.value.trim());
      if (text.value.trim() === "" || !isFinite(v)) {
        fieldError(p.name, `“${text.value}” is not a number`);
        return;
      }
      tuner.released = performance.now();
      requestSimulation({...tuner.values, [p.name]: v}, p.name);
    };
    text.addEventListener("keydown", (e) => { if (e.key === "Enter") typed(); });
    text.addEventListener("change", typed);
    setValue(p, p.start);
  }
  $("fixed").textContent = fixed.length ? "fixed: " + fixed.join(" · ") : "";
}

function paramOf(name) { return tuner.info.parameters.find((p) => p.name === name); }

function setValue(p, v) {
  tuner.values[p.name] = v;
  const box = $(`box-${p.name}`);
  box.value = fmt(v, 6);
  box.dataset.sent = box.value;
  $(`range-${p.name}`).value = toSlider(p, v);
}

function fieldError(name, message) {
  const el = document.querySelector(`.slider[data-name="${name}"]`);
  if (!el) return;
  const err = el.querySelector(".error");
  el.classList.toggle("invalid", !!message);
  err.textContent = message || "";
  err.classList.toggle("hidden", !message);
}

function setAll(values) {
  for (const p of tuner.info.parameters) {
    if (p.free && values[p.name] !== undefined) { setValue(p, values[p.name]); fieldError(p.name, null); }
  }
}

// --------------------------------------------------------------- simulate --
// One request in flight; while it runs only the latest values wait (no queue).
// A release (slider "change", Enter in a box) stamps the request that will show its
// values; the latency is from that stamp to the frame after the curves are drawn.
function requestSimulation(values = null, typedName = null) {
  const job = {values: values || {...tuner.values}, typedName, released: tuner.released};
  tuner.released = null;
  job.key = JSON.stringify(freeOnly(job.values));
  const current = tuner.current;
  if (current && current.key === job.key && !tuner.pending && !typedName) {
    if (current.released === null) current.released = job.released;   // already on its way
    return;
  }
  if (!current && !tuner.pending && tuner.lastKey === job.key && !typedName) {
    if (job.released !== null) recordLatency(job.released, tuner.lastSim);   // already drawn
    return;
  }
  if (tuner.pending && job.released === null) job.released = tuner.pending.released;
  tuner.pending = job;
  if (!current) nextSimulation();
}

function recordLatency(released, sim) {
  requestAnimationFrame(() => {          // the curves are on screen after this frame
    const ms = performance.now() - released;
    tuner.latencies.push(ms);
    console.log(`tune-latency-ms ${ms.toFixed(1)} (server ${(sim.seconds * 1000).toFixed(1)} ms)`);
  });
}

async function nextSimulation() {
  const job = tuner.pending;
  if (!job) return;
  tuner.pending = null;
  tuner.current = job;
  tuner.inFlight = true;
  $("status").textContent = "simulating…";
  try {
    const sim = await api("/api/simulate", {parameters: freeOnly(job.values)});
    if (job.typedName) { setValue(paramOf(job.typedName), job.values[job.typedName]); fieldError(job.typedName, null); }
    tuner.lastSim = sim;
    tuner.lastKey = job.key;
    tuner.simCount += 1;
    render(sim);
    banner(null);
    if (job.released !== null) recordLatency(job.released, sim);
    $("status").textContent = `simulated in ${(sim.seconds * 1000).toFixed(0)} ms`;
    scheduleAnalysis();
  } catch (e) {
    if (job.typedName) fieldError(job.typedName, e.message);
    banner(e.message);
    $("status").textContent = "";
  } finally {
    tuner.current = null;
    tuner.inFlight = false;
    if (tuner.pending) nextSimulation();
  }
}

function freeOnly(values) {
  const out = {};
  for (const p of tuner.info.parameters) if (p.free) out[p.name] = values[p.name];
  return out;
}

// ---------------------------------------------------------------- analysis --
// f, zeta, A of the simulated sway and the sensitivity strip follow the curves; a
// request for a point the slider has left is answered "superseded" and dropped.
let analysisTimer = null, analysisSeq = 0;
function scheduleAnalysis() {
  clearTimeout(analysisTimer);
  analysisTimer = setTimeout(async () => {
    const seq = ++analysisSeq;
    try {
      const r = await api("/api/analysis", {parameters: freeOnly(tuner.values)});
      if (seq !== analysisSeq || r.superseded) return;
      tuner.sensitivity = r.sensitivity;
      tuner.simCharacteristics = r.characteristics;
      drawCharacteristics(r.characteristics);
      drawSensitivity(r.sensitivity);
    } catch (e) { /* the simulation shows the error */ }
  }, 60);
}

function drawSensitivity(s) {
  const box = $("sensitivity");
  box.innerHTML = "";
  for (const [name, rel] of Object.entries(s.relative)) {
    const g = s.gradient[name], p = paramOf(name), v = tuner.values[name];
    const bound = v <= p.lower * (1 + 1e-9) ? " · at lower bound" : v >= p.upper * (1 - 1e-9) ? " · at upper bound" : "";
    box.insertAdjacentHTML("beforeend", `
      <div class="pname">${name}</div>
      <div class="bar" title="∂J/∂ln ${name} = ${fmt(g)} mm²"><div class="${g < 0 ? "down" : ""}" style="width:${(100 * rel).toFixed(1)}%"></div></div>
      <div class="num">${(100 * rel).toFixed(0)} % · ${g < 0 ? "raise p: J falls" : g > 0 ? "raise p: J rises" : "no effect"}${bound}</div>`);
  }
}

// ------------------------------------------------------------------ render --
function render(sim) {
  $("J").textContent = fmt(sim.J, 5);
  $("rms").textContent = fmt(sim.rms, 4);
  drawPlots(sim);
}

function drawCharacteristics(simulated) {
  const meas = tuner.info.measured;
  const tbody = $("chars").querySelector("tbody");
  tbody.innerHTML = "";
  for (const m of Object.keys(meas.markers)) {
    const a = meas.characteristics[m] || {}, b = (simulated || {})[m] || {};
    const w = tuner.info.criterion.markers[m];
    tbody.insertAdjacentHTML("beforeend", `<tr><td>${m.replace("_", " ")}${w ? ` <small>w=${w}</small>` : ""}</td>
      <td>${fmt(a.f, 4)} / ${fmt(b.f, 4)}</td><td>${fmt(a.zeta, 3)} / ${fmt(b.zeta, 3)}</td>
      <td>${fmt(a.A, 4)} / ${fmt(b.A, 4)}</td></tr>`);
  }
}

function ensurePlots(markers) {
  const box = $("plots");
  if (box.dataset.markers === markers.join(",")) return;
  box.dataset.markers = markers.join(",");
  box.innerHTML = markers.map((m) => `<div class="plot"><canvas id="plot-${m}" data-marker="${m}"></canvas></div>`).join("");
}

function drawPlots(sim) {
  const meas = tuner.info.measured;
  const markers = Object.keys(meas.markers);
  ensurePlots(markers);
  const note = tuner.info.criterion.fit_offset ? "simulated + fitted reference offset b (fit_offset)" : "";
  $("plot-note").textContent = `${tuner.info.criterion.window} s window · ${note}`;
  for (const m of markers) {
    const sx = sim.markers[m], off = (sim.offsets && sim.offsets[m]) || 0;
    const simulated = sx ? sx.map((x) => x + off) : null;
    const title = `${m.replace("_", " ")}${tuner.info.criterion.markers[m] ? "  (in J)" : ""}` +
      (off ? `   b = ${off >= 0 ? "+" : ""}${off.toFixed(3)} mm` : "");
    drawPlot($(`plot-${m}`), meas.time, meas.markers[m], sim.time, simulated, title);
  }
}

function niceTicks(lo, hi, n = 5) {
  const span = hi - lo || 1, raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((f) => f * mag).find((s) => span / s <= n) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) out.push(+v.toFixed(10));
  return out;
}

function drawPlot(canvas, tm, ym, ts, ys, title) {
  const dpr = window.devicePixelRatio || 1, W = canvas.clientWidth, H = canvas.clientHeight;
  if (canvas.width !== Math.round(W * dpr)) { canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr); }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  const L = 56, R = 12, T = 22, B = 28;
  const tmax = tm[tm.length - 1];
  let lo = Infinity, hi = -Infinity;
  for (const v of ym) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (ys) for (let i = 0; i < ts.length && ts[i] <= tmax + 1e-9; i++) { lo = Math.min(lo, ys[i]); hi = Math.max(hi, ys[i]); }
  const pad = 0.06 * (hi - lo || 1); lo -= pad; hi += pad;
  const X = (t) => L + (W - L - R) * t / tmax, Y = (v) => T + (H - T - B) * (hi - v) / (hi - lo);
  ctx.font = "11px Inter, Segoe UI, Arial, sans-serif";
  ctx.strokeStyle = "#e6e9ef"; ctx.fillStyle = "#6b7686"; ctx.lineWidth = 1;
  ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (const v of niceTicks(lo, hi)) {
    ctx.beginPath(); ctx.moveTo(L, Y(v)); ctx.lineTo(W - R, Y(v)); ctx.stroke();
    ctx.fillText(String(v), L - 6, Y(v));
  }
  ctx.textAlign = "center"; ctx.textBaseline = "top";
  for (const t of niceTicks(0, tmax, 8)) {
    ctx.beginPath(); ctx.moveTo(X(t), T); ctx.lineTo(X(t), H - B); ctx.stroke();
    ctx.fillText(String(t), X(t), H - B + 6);
  }
  ctx.strokeStyle = "#c3c9d3"; ctx.strokeRect(L, T, W - L - R, H - T - B);
  ctx.save(); ctx.translate(12, T + (H - T - B) / 2); ctx.rotate(-Math.PI / 2);
  ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.fillText("x deflection, mm", 0, 0); ctx.restore();
  ctx.textAlign = "right"; ctx.textBaseline = "top"; ctx.fillText("time since release, s", W - R, H - 12);
  ctx.textAlign = "left"; ctx.textBaseline = "alphabetic"; ctx.fillStyle = "#1c2430";
  ctx.font = "600 12px Inter, Segoe UI, Arial, sans-serif"; ctx.fillText(title, L, T - 7);
  ctx.save(); ctx.beginPath(); ctx.rect(L, T, W - L - R, H - T - B); ctx.clip();
  dots(ctx, tm, ym, X, Y, "#8a94a3");
  if (ys) line(ctx, ts, ys, X, Y, "#1f6feb", 1.8, tmax);
  ctx.restore();
}

function dots(ctx, t, y, X, Y, color) {
  ctx.fillStyle = color;
  for (let i = 0; i < t.length; i++) { ctx.beginPath(); ctx.arc(X(t[i]), Y(y[i]), 1.5, 0, 2 * Math.PI); ctx.fill(); }
}

function line(ctx, t, y, X, Y, color, width, tmax = Infinity) {
  ctx.strokeStyle = color; ctx.lineWidth = width; ctx.lineJoin = "round"; ctx.beginPath();
  for (let i = 0; i < t.length && t[i] <= tmax + 1e-9; i++) (i ? ctx.lineTo : ctx.moveTo).call(ctx, X(t[i]), Y(y[i]));
  ctx.stroke();
}

// ------------------------------------------------------------------ refine --
let pollTimer = null, lastRefineState = null;
async function startRefine() {
  try {
    tuner.refineOwner = true;
    const st = await api("/api/refine", {parameters: freeOnly(tuner.values)});
    showRefine(st);
  } catch (e) { tuner.refineOwner = false; banner(e.message); }
  poll();
}

async function poll() {
  clearTimeout(pollTimer);
  let st = null;
  try { st = await api("/api/refine"); showRefine(st); } catch (e) { /* server gone: banner by others */ }
  pollTimer = setTimeout(poll, st && st.state === "running" ? 200 : 1500);
}

function showRefine(st) {
  const running = st.state === "running";
  $("fit").disabled = running || !(tuner.info && tuner.info.measured);
  $("cancel").disabled = !running;
  const best = st.best ? `best J = ${fmt(st.best.J, 5)} mm²` : "";
  const text = {idle: "idle", running: `running · ${st.simulations} simulations · ${best}`,
    done: `done · ${st.message}`, cancelled: `cancelled · ${st.message}${best ? " · " + best : ""}`,
    failed: `failed · ${st.message}`}[st.state];
  $("progress-text").textContent = text;
  drawHistory(st.history || []);
  if (lastRefineState === "running" && st.state !== "running") {
    if (st.state === "done" && st.result && tuner.refineOwner) {
      setAll(st.result.parameters);
      requestSimulation();
      banner(`fit from here: ${st.message}` + (st.result.at_bound.length ? `; at a bound: ${st.result.at_bound.join(", ")}` : ""), "info");
    } else if (st.state === "failed") banner(`fit from here failed: ${st.message}`);
    tuner.refineOwner = false;
  }
  lastRefineState = st.state;
  tuner.refine = st;
}

function drawHistory(h) {
  const c = $("progress-plot"), dpr = window.devicePixelRatio || 1;
  const W = c.clientWidth || 300, H = c.clientHeight || 60;
  c.width = Math.round(W * dpr); c.height = Math.round(H * dpr);
  const ctx = c.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  if (h.length < 2) {
    ctx.fillStyle = "#9aa3b1"; ctx.font = "11px Inter, Arial, sans-serif"; ctx.textAlign = "center";
    ctx.fillText("J per step appears here while a fit runs", W / 2, H / 2 + 4); return;
  }
  const lg = h.map((v) => Math.log10(Math.max(v, 1e-12)));
  let best = Infinity; const run = lg.map((v) => (best = Math.min(best, v)));
  const lo = Math.min(...lg), hi = Math.max(...lg) || lo + 1;
  const X = (i) => 4 + (W - 8) * i / (h.length - 1), Y = (v) => 4 + (H - 8) * (hi - v) / ((hi - lo) || 1);
  ctx.strokeStyle = "#c9d3e3"; ctx.lineWidth = 1; ctx.beginPath();
  lg.forEach((v, i) => (i ? ctx.lineTo(X(i), Y(v)) : ctx.moveTo(X(i), Y(v)))); ctx.stroke();
  ctx.strokeStyle = "#1f6feb"; ctx.lineWidth = 1.8; ctx.beginPath();
  run.forEach((v, i) => (i ? ctx.lineTo(X(i), Y(v)) : ctx.moveTo(X(i), Y(v)))); ctx.stroke();
  ctx.fillStyle = "#6b7686"; ctx.font = "10px Inter, Arial, sans-serif"; ctx.fillText("log J per step · best so far", 6, 12);
}

// -------------------------------------------------------------------- save --
// A file that exists is answered 409; it is replaced only after the user confirms.
async function save() {
  const request = {parameters: freeOnly(tuner.values), name: $("save-name").value};
  try {
    let r;
    try { r = await api("/api/save", request); }
    catch (e) {
      if (e.status !== 409) throw e;
      if (!window.confirm(`${e.message.replace(/;.*$/, "")}. Overwrite it?`)) {
        $("save-text").textContent = "not saved"; return;
      }
      r = await api("/api/save", {...request, overwrite: true});
    }
    $("save-text").textContent = `saved ${r.path}`;
    tuner.saved = r;
  } catch (e) { $("save-text").textContent = ""; banner(e.message); }
}

// --------------------------------------------------------------- recording --
function fillRecordingForm(rec) {
  const f = $("recording-form");
  if (!rec) return;
  f.path.value = rec.path || ""; f.marker_map.value = rec.marker_map || "";
  f.axis.value = rec.axis || "x"; f.release_time.value = rec.release_time ?? "";
  f.sway_csv.checked = !!rec.sway_csv;
}

async function loadRecording(ev) {
  ev.preventDefault();
  const f = $("recording-form");
  try {
    const info = await api("/api/recording", {path: f.path.value, marker_map: f.marker_map.value,
      axis: f.axis.value, release_time: f.release_time.value, sway_csv: f.sway_csv.checked});
    start(info);
  } catch (e) { banner(e.message); }
}

// ------------------------------------------------------------------- start --
function start(info) {
  tuner.info = info;
  tuner.lastKey = null;             // a new recording: the same values need a new J
  const rec = info.recording ? info.recording.path.split("/").pop() : "no recording";
  $("config").textContent = `${rec} · h = ${info.height / 1000} m · load ${info.load} kg · ${info.model} · fit rtol ${Number(info.rtol).toPrecision(3)}`;
  $("space-name").textContent = info.space;
  fillRecordingForm(info.recording);
  if (!tuner.built) { buildSliders(info.parameters); tuner.built = true; }
  if (info.error || !info.measured) {
    $("recording-box").open = true;
    banner(info.error || "no recording loaded");
    $("fit").disabled = true; $("save").disabled = true;
    $("empty").classList.remove("hidden"); $("plots").innerHTML = ""; $("plots").dataset.markers = "";
    return;
  }
  $("fit").disabled = false; $("save").disabled = false;
  $("empty").classList.add("hidden");
  banner(null);
  drawCharacteristics(null);
  requestSimulation();
}

async function main() {
  $("banner-close").addEventListener("click", () => banner(null));
  $("fit").addEventListener("click", startRefine);
  $("cancel").addEventListener("click", async () => { try { showRefine(await api("/api/refine/cancel", {})); } catch (e) { banner(e.message); } });
  $("reset").addEventListener("click", () => { setAll(tuner.start); requestSimulation(); });
  $("save").addEventListener("click", save);
  $("recording-form").addEventListener("submit", loadRecording);
  window.addEventListener("resize", () => tuner.lastSim && drawPlots(tuner.lastSim));
  try { start(await api("/api/state")); } catch (e) { banner(e.message); }
  poll();
}
main();
