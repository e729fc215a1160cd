// rths scope: draws what /events sends (uPlot charts), keeps no state on the server.
"use strict";

const RECENT_S = 10;
const STATES = ["idle", "armed", "ramp-in", "running", "ramp-out", "done", "abort", "latched"];
const FAULT_STATES = ["abort", "latched"];
const COLORS = { target: "#1f77b4", measured: "#d62728", command: "#2ca02c", ex: "#9467bd", ef: "#ff7f0e",
  a: ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd"] };

let channels = [];          // names, from the server
const recent = { t: [], cols: [] };
const whole = { t: [], cols: [] };
const sync = { t: [], cols: [] };   // columns as ev.sync_columns names them
let syncColumns = ["x_t", "x_p", "f_t", "f_m", "x_e", "f_r"];
let misses = [];            // [t, late, skipped]
let lastHistDraw = 0;
let events = 0;

const statusEl = document.getElementById("status");

function ch(name) { return channels.indexOf(name); }

function width(el) { return Math.max(300, Math.floor(el.clientWidth || 600)); }

// Red marks on the time axis where plant-sim counted late or skipped ticks (a rug along the bottom
// of the plot, so that many misses do not hide the traces).
function drawMisses(u) {
  if (!misses.length) return;
  const ctx = u.ctx, [x0, x1] = [u.scales.x.min, u.scales.x.max];
  const bottom = u.bbox.top + u.bbox.height, h = Math.round(10 * devicePixelRatio);
  ctx.save();
  ctx.strokeStyle = "rgba(207,34,46,0.9)";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (const [t] of misses) {
    if (t < x0 || t > x1) continue;
    const x = Math.round(u.valToPos(t, "x", true)) + 0.5;
    ctx.moveTo(x, bottom);
    ctx.lineTo(x, bottom - h);
  }
  ctx.stroke();
  ctx.restore();
}

// uPlot draws the series in order, the last on top: a target goes after its measurement, dashed
// and wider, so that where they coincide both show (the measured line through the dash's gaps);
// f_t − f_m likewise goes dashed over x_t − x_p.
const STRIPS = [
  { title: "Displacement (mm): measured x_p, target x_t (dashed)", series: [["x_p", COLORS.measured], ["x_t", COLORS.target, [6, 4], null, 1.8]] },
  { title: "Force (kN): measured f_m, target f_t (dashed)", series: [["f_m", COLORS.measured], ["f_t", COLORS.target, [6, 4], null, 1.8]] },
  { title: "Command x_c (mm)", series: [["x_c", COLORS.command]] },
  { title: "Tracking error: x_t − x_p (mm, left), f_t − f_m (kN, right, dashed)", series: [["e_x", COLORS.ex, null, "mm"], ["e_f", COLORS.ef, [6, 4], "kN", 1.6]] },
  // The parameters differ by decades: each as its change from its first value, as rths plot does
  // (the server sends them so; one that starts at 0 is sent raw).
  { title: "Compensator parameters a0 … a3: change from the start (%)", params: true,
    series: [["a0", COLORS.a[0]], ["a1", COLORS.a[1]], ["a2", COLORS.a[2]], ["a3", COLORS.a[3]]] },
];

const strips = [];
const AXIS = "#333";   // {def, recent: uPlot, whole: uPlot}

function stripOpts(def, title, el, isRecent) {
  const scales = { x: { time: false } };
  if (isRecent) scales.x.range = (u, min, max) => [Math.max(0, max - RECENT_S), Math.max(max, RECENT_S)];
  const axes = [{ label: "test time (s)", size: 36, stroke: AXIS }];
  const seenScales = [];
  const series = [{ label: "t (s)" }];
  for (const [name, stroke, dash, scale, w] of def.series) {
    const s = { label: name, stroke, width: w || 1.2, scale: scale || "y", points: { show: false } };
    if (dash) s.dash = dash;
    series.push(s);
    if (!seenScales.includes(s.scale)) {
      seenScales.push(s.scale);
      scales[s.scale] = { auto: true };
      axes.push({ scale: s.scale, side: seenScales.length === 1 ? 3 : 1, size: 56,
        grid: { show: seenScales.length === 1 }, stroke: scale ? stroke : AXIS });
    }
  }
  return { title, width: width(el), height: 170, scales, series, axes, legend: { live: false },
    cursor: { drag: { x: false, y: false } }, hooks: { draw: [drawMisses] } };
}

function buildStrips() {
  const box = document.getElementById("strips");
  for (const def of STRIPS) {
    const a = document.createElement("div"), b = document.createElement("div");
    a.className = b.className = "chart";
    box.append(a, b);
    const empty = [[], ...def.series.map(() => [])];
    const s = {
      def,
      recent: new uPlot(stripOpts(def, def.title + " — last 10 s", a, true), empty, a),
      whole: new uPlot(stripOpts(def, def.title + " — whole test", b, false), empty, b),
    };
    strips.push(s);
    // What uPlot was given, in its drawing order, for a reader of the page (and its tests).
    for (const [el, u] of [[a, s.recent], [b, s.whole]]) {
      el.dataset.strip = def.series.map(([n]) => n).join(",");
      el.dataset.order = u.series.slice(1).map(x => x.label).join(",");
      el.dataset.dashed = u.series.slice(1).filter(x => x.dash).map(x => x.label).join(",");
      el.dataset.title = u.root.querySelector(".u-title").textContent;
    }
  }
}

// The parameters' first values, under the charts' titles (the traces are changes from them).
function paramTitles(aStart) {
  if (!aStart) return;
  const text = aStart.map((a, i) => `a${i} ${a === 0 ? "raw (starts at 0)" : "from " + Number(a).toPrecision(4)}`).join(", ");
  for (const s of strips) {
    if (!s.def.params) continue;
    for (const [u, tail] of [[s.recent, " — last 10 s"], [s.whole, " — whole test"]]) {
      const t = u.root.querySelector(".u-title");
      t.textContent = `${s.def.title}${tail}: ${text}`;
      u.root.parentElement.dataset.title = t.textContent;
    }
  }
}

function diagonal(u) {
  const ctx = u.ctx, lo = Math.max(u.scales.x.min, u.scales.y.min), hi = Math.min(u.scales.x.max, u.scales.y.max);
  if (!(hi > lo)) return;
  ctx.save();
  ctx.strokeStyle = "#999";
  ctx.setLineDash([4, 4]);
  ctx.beginPath();
  ctx.moveTo(u.valToPos(lo, "x", true), u.valToPos(lo, "y", true));
  ctx.lineTo(u.valToPos(hi, "x", true), u.valToPos(hi, "y", true));
  ctx.stroke();
  ctx.restore();
}

// The measured-against-target trajectory in data order (uPlot's own line paths assume ascending x).
function trajectory(u, si) {
  const [xs, ys] = u.data[si];
  const p = new Path2D();
  for (let i = 0; i < xs.length; i++) {
    if (xs[i] === null || ys[i] === null) continue;
    const x = u.valToPos(xs[i], "x", true), y = u.valToPos(ys[i], "y", true);
    if (i === 0) p.moveTo(x, y); else p.lineTo(x, y);
  }
  return { stroke: p, fill: null, clip: null, band: null, gaps: null, flags: 0 };
}

const SYNCS = [
  { title: "x_p against x_t (mm)", x: "x_t", y: "x_p", xl: "target x_t (mm)", yl: "measured x_p (mm)" },
  { title: "f_m against f_t (kN)", x: "f_t", y: "f_m", xl: "target f_t (kN)", yl: "measured f_m (kN)" },
];
function syncCol(name) { return sync.cols[syncColumns.indexOf(name)] || []; }
const syncCharts = [];

function buildSync() {
  const box = document.getElementById("sync");
  for (const def of SYNCS) {
    const el = document.createElement("div");
    el.className = "chart";
    box.append(el);
    syncCharts.push({ def, u: new uPlot({
      mode: 2, title: def.title, width: 380, height: 340,
      scales: { x: { time: false, auto: true }, y: { auto: true } },
      series: [{}, { label: def.title, stroke: COLORS.measured, width: 1, points: { show: false }, paths: trajectory,
        facets: [{ scale: "x", auto: true }, { scale: "y", auto: true }] }],
      axes: [{ label: def.xl, size: 40, stroke: AXIS }, { label: def.yl, size: 56, stroke: AXIS }],
      legend: { show: false }, cursor: { show: false }, hooks: { draw: [diagonal] },
    }, [null, [[], []]], el) });
  }
}

// The specimen's loop, f_r against x_e, from the sync points: drawn only for a hysteretic specimen
// (a linear one's f_r = k x_e is a line; a rig that does not model f_r has none).
const LOOP_TITLE = "specimen hysteresis: f_r against x_e";
let specimen = null;        // "hysteretic", "linear", "not modelled", or null before any row
let loopChart = null;

function drawLoop() {
  const box = document.getElementById("loop-box"), el = document.getElementById("loop");
  const none = document.getElementById("loop-none");
  const xe = syncCol("x_e"), fr = syncCol("f_r");
  // The points where both are finite, in order.
  const xs = [], ys = [];
  for (let i = 0; i < Math.min(xe.length, fr.length); i++) {
    if (xe[i] !== null && fr[i] !== null && isFinite(xe[i]) && isFinite(fr[i])) { xs.push(xe[i]); ys.push(fr[i]); }
  }
  const shown = specimen === "hysteretic" && xs.length > 0;
  box.dataset.specimen = specimen || "";
  box.dataset.shown = String(shown);
  box.dataset.points = String(shown ? xs.length : 0);
  if (!shown) {
    el.style.display = "none";
    none.style.display = "";
    none.textContent = specimen === "linear" ? "linear specimen: no loop (its f_r is k·x_e)"
      : specimen === "not modelled" ? "the rig does not model the specimen's restoring force f_r: no loop"
      : specimen === "hysteretic" ? "no finite f_r yet" : "no rows yet";
    box.dataset.rangeX = box.dataset.rangeF = "";
    return;
  }
  el.style.display = "";
  none.style.display = "none";
  if (!loopChart) {
    const c = document.createElement("div");
    c.className = "chart";
    el.append(c);
    loopChart = new uPlot({
      mode: 2, title: LOOP_TITLE, width: 480, height: 380,
      scales: { x: { time: false, auto: true }, y: { auto: true } },
      series: [{}, { label: LOOP_TITLE, stroke: COLORS.target, width: 1, points: { show: false }, paths: trajectory,
        facets: [{ scale: "x", auto: true }, { scale: "y", auto: true }] }],
      axes: [{ label: "x_e (mm)", size: 40, stroke: AXIS }, { label: "f_r (kN)", size: 56, stroke: AXIS }],
      legend: { show: false }, cursor: { show: false },
    }, [null, [[], []]], c);
  }
  loopChart.setData([null, [xs, ys]]);
  box.dataset.rangeX = `${Math.min(...xs)},${Math.max(...xs)}`;
  box.dataset.rangeF = `${Math.min(...ys)},${Math.max(...ys)}`;
}

const HISTS = [
  { key: "ring", title: "Ring closure after the slot (plant-sim)" },
  { key: "wake", title: "Wake-up lateness (plant-sim)" },
  { key: "compute:plant-sim", title: "Compute: plant-sim" },
  { key: "compute:numerical-substructure", title: "Compute: numerical substructure" },
  { key: "compute:controller", title: "Compute: controller" },
];
const histCharts = [];
let edges = [];

function fmtUs(us) {
  if (us >= 1000) return (us / 1000).toPrecision(2) + " ms";
  if (us >= 100) return Math.round(us) + " µs";
  if (us >= 1) return us.toPrecision(2).replace(/\.0$/, "") + " µs";
  return Math.round(us * 1000) + " ns";
}

function buildHists() {
  const box = document.getElementById("hists");
  for (const def of HISTS) {
    const el = document.createElement("div");
    el.className = "chart";
    box.append(el);
    histCharts.push({ def, u: new uPlot({
      title: def.title, width: 262, height: 200,
      scales: { x: { time: false }, y: { distr: 3, log: 10 } },
      series: [{ label: "from" }, { label: "ticks", stroke: "#1f6feb", fill: "rgba(31,111,235,0.35)",
        paths: uPlot.paths.bars({ size: [1, 100], align: 1 }), points: { show: false } }],
      axes: [
        { size: 36, stroke: AXIS, values: (u, splits) => splits.map(i => edges[Math.round(i)] !== undefined ? fmtUs(edges[Math.round(i)]) : "") ,
          splits: (u, axisIdx, min, max) => {
            // One label per octave, or per two or four when the range is wide.
            const step = max - min > 40 ? 16 : max - min > 20 ? 8 : 4, s = [];
            for (let i = Math.ceil(min); i <= max; i++) if (i % step === 0) s.push(i);
            return s;
          } },
        { size: 44, stroke: AXIS, values: (u, vals) => vals.map(v => v >= 1e6 ? v / 1e6 + "M" : v >= 1e3 ? v / 1e3 + "k" : v) },
      ],
      legend: { show: false }, cursor: { show: false },
    }, [[], []], el) });
  }
}

function histCounts(hist, key) {
  if (!hist) return null;
  if (key.startsWith("compute:")) return hist.compute ? hist.compute[key.slice(8)] : null;
  return hist[key];
}

function drawHists(hist) {
  document.getElementById("hists").style.display = hist ? "" : "none";
  document.getElementById("hists-none").style.display = hist ? "none" : "";
  if (!hist) return;
  edges = hist.edges_us;
  let ringTotal = 0;
  for (const { def, u } of histCharts) {
    const c = histCounts(hist, def.key);
    if (!c) { u.setData([[], []]); continue; }
    let lo = c.findIndex(v => v > 0), hi = c.length - 1 - [...c].reverse().findIndex(v => v > 0);
    if (lo < 0) { u.setData([[], []]); continue; }
    lo = Math.max(0, lo - 2); hi = Math.min(c.length - 1, hi + 2);
    const xs = [], ys = [];
    for (let i = lo; i <= hi; i++) { xs.push(i); ys.push(c[i] > 0 ? c[i] : null); }
    u.setData([xs, ys]);
    if (def.key === "ring") ringTotal = c.reduce((a, b) => a + b, 0);
  }
  statusEl.dataset.histRing = String(ringTotal);
}

function append(dst, src, n) {
  if (!src) return;
  dst.t.push(...src.t);
  while (dst.cols.length < src.cols.length) dst.cols.push([]);
  src.cols.forEach((c, i) => dst.cols[i].push(...c));
}

function trimRecent() {
  const last = recent.t.length ? recent.t[recent.t.length - 1] : 0;
  let k = 0;
  while (k < recent.t.length && recent.t[k] < last - RECENT_S - 0.5) k++;
  if (k > 0) { recent.t.splice(0, k); recent.cols.forEach(c => c.splice(0, k)); }
}

// Each series' lowest and highest value as drawn, "lo,hi" (for a reader of the page).
function spreads(el, u) {
  u.series.slice(1).forEach((s, i) => {
    let lo = Infinity, hi = -Infinity;
    for (const v of u.data[i + 1]) if (v !== null && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    el.dataset["range_" + s.label] = isFinite(lo) ? `${lo},${hi}` : "";
  });
}

function drawStrips() {
  for (const s of strips) {
    const idx = s.def.series.map(([name]) => ch(name));
    s.recent.setData([recent.t, ...idx.map(i => recent.cols[i] || [])]);
    s.whole.setData([whole.t, ...idx.map(i => whole.cols[i] || [])]);
    if (s.def.params) spreads(s.whole.root.parentElement, s.whole);
  }
  for (const { def, u } of syncCharts) u.setData([null, [syncCol(def.x), syncCol(def.y)]]);
  drawLoop();
  statusEl.dataset.pointsRecent = String(recent.t.length);
  statusEl.dataset.pointsWhole = String(whole.t.length);
  statusEl.dataset.pointsSync = String(sync.t.length);
}

function fmt(x, d = 1) { return (x === null || x === undefined || !isFinite(x)) ? "–" : Number(x).toFixed(d); }

function drawStates(state, summary) {
  const el = document.getElementById("states");
  const main = ["idle", "armed", "ramp-in", "running", "ramp-out", "done"];
  const fault = ["abort", "latched"];
  const pill = s => `<span class="state${FAULT_STATES.includes(s) ? " fault" : ""}${s === state ? " on" : ""}">${s}</span>`;
  el.innerHTML = main.map(pill).join('<span class="arrow">→</span>') +
    '<span class="arrow" style="margin-left:12px">|</span>' + fault.map(pill).join('<span class="arrow">→</span>');
  el.dataset.state = state || "";
  const stop = document.getElementById("stop");
  if (summary) {
    const faulty = summary.complete === false || FAULT_STATES.includes(summary.test_state);
    let text = `stop reason: ${summary.stop_reason || summary.status}`;
    if (summary.incomplete_reason) text += ` — ${summary.incomplete_reason}`;
    if (summary.trip) text += ` — tripped: ${summary.trip}`;
    if (summary.errors) text += " — " + Object.entries(summary.errors).map(([r, e]) => `${r}: ${e}`).join("; ");
    text += `; ${summary.ticks} ticks, late ${summary.late_ticks ?? "–"}, skipped ${summary.skipped_ticks ?? "–"}` +
      `, J2 ${fmt(summary.j2_pct, 3)} %, A2 ${fmt(summary.a2_pct, 3)} %`;
    stop.textContent = text;
    stop.className = faulty ? "fault" : "";
  } else {
    stop.textContent = "";
  }
}

function drawDaemons(ev) {
  const t = document.getElementById("daemons");
  const head = "<tr><th>daemon</th><th>state</th><th>tick</th><th>compute last / max (µs)</th>" +
    "<th>late</th><th>skipped</th><th>longest run</th><th>wake-up p50 / p99 / max (µs)</th>" +
    "<th>ring p50 / p99 / max (µs)</th><th>running J2 / A2 (%)</th></tr>";
  let rows = "";
  if (ev.daemons) {
    for (const d of ev.daemons) {
      if (!d.seen) { rows += `<tr><td>${d.name}</td><td colspan="9" style="text-align:left;color:#999">not seen</td></tr>`; continue; }
      const stale = d.age_s > 2 ? ` <span style="color:#cf222e">(silent ${d.age_s.toFixed(0)} s)</span>` : "";
      const p = d.wake_us ? `${fmt(d.wake_us[0])} / ${fmt(d.wake_us[1])} / ${fmt(d.wake_us[3])}` : "";
      const r = d.ring_us ? `${fmt(d.ring_us[0])} / ${fmt(d.ring_us[1])} / ${fmt(d.ring_us[3])}` : "";
      const j = d.running_pct ? `${fmt(d.running_pct[0], 3)} / ${fmt(d.running_pct[1], 3)}` : "";
      rows += `<tr data-role="${d.name}" data-state="${d.state}" data-tick="${d.tick}"><td>${d.name}${stale}</td><td>${d.state}</td><td>${d.tick} / ${d.ticks_total}</td>` +
        `<td>${fmt(d.compute_us[0], 2)} / ${fmt(d.compute_us[1], 2)}</td><td>${d.late_ticks ?? ""}</td><td>${d.skipped_ticks ?? ""}</td>` +
        `<td>${d.max_consecutive_misses ?? ""}</td><td>${p}</td><td>${r}</td><td>${j}</td></tr>`;
    }
  } else if (ev.summary) {
    const s = ev.summary, pc = v => v ? `${fmt(v.p50)} / ${fmt(v.p99)} / ${fmt(v.max)}` : "–";
    for (const name of ["plant-sim", "numerical-substructure", "controller"]) {
      const c = s.compute_us && s.compute_us[name];
      const clock = name === "plant-sim";
      rows += `<tr data-role="${name}" data-state="${s.test_state ?? ""}"><td>${name}</td><td>${s.test_state ?? "–"}</td><td>${s.ticks}</td>` +
        `<td>p50 ${c ? fmt(c.p50, 2) : "–"} / max ${c ? fmt(c.max, 2) : "–"}</td><td>${clock ? s.late_ticks ?? "–" : ""}</td>` +
        `<td>${clock ? s.skipped_ticks ?? "–" : ""}</td><td>${clock ? s.max_consecutive_misses ?? "–" : ""}</td>` +
        `<td>${clock ? pc(s.wake_us) : ""}</td><td>${clock ? pc(s.ring_us) : ""}</td><td>${name === "controller" ? fmt(s.j2_pct, 3) + " / " + fmt(s.a2_pct, 3) : ""}</td></tr>`;
    }
    rows += `<tr><td colspan="10" style="text-align:left;color:#777">from summary.json (the test has ended; per-tick histograms come from live telemetry)</td></tr>`;
  }
  t.innerHTML = head + rows;
}

function onEvent(ev) {
  events++;
  channels = ev.channels || channels;
  if (ev.reset) {
    for (const s of [recent, whole]) { s.t.length = 0; s.cols = []; }
    sync.t.length = 0; sync.cols = [];
    specimen = null;
  }
  append(recent, ev.fine);
  append(whole, ev.coarse);
  syncColumns = ev.sync_columns || syncColumns;
  specimen = ev.specimen === undefined ? specimen : ev.specimen;
  append(sync, ev.sync);
  trimRecent();
  misses = ev.misses || misses;
  drawStrips();
  const now = Date.now();
  if (now - lastHistDraw >= 1000 || ev.reset) {
    lastHistDraw = now;
    drawHists(ev.hist);
  }
  // With every event, as the header's state: both come from the same source (ev.source).
  drawDaemons(ev);
  drawStates(ev.state, ev.summary);
  paramTitles(ev.a_start);
  let text = ev.status;
  if (ev.tick !== null && ev.tick !== undefined) {
    const fs = ev.fs_hz || (ev.summary && ev.summary.fs_hz) || 4096;
    text += ` — tick ${ev.tick}` + (ev.ticks_total ? ` of ${ev.ticks_total}` : "") + ` (${(ev.tick / fs).toFixed(2)} s)`;
  }
  const lateTotal = misses.reduce((a, m) => a + m[1], 0), skippedTotal = misses.reduce((a, m) => a + m[2], 0);
  if (ev.daemons) text += ` — misses marked: ${lateTotal} late, ${skippedTotal} skipped`;
  if (ev.error) text += ` — ${ev.error}`;
  statusEl.textContent = text;
  statusEl.dataset.live = String(!!ev.live);
  statusEl.dataset.tick = ev.tick === null || ev.tick === undefined ? "" : String(ev.tick);
  statusEl.dataset.state = ev.state || "";
  statusEl.dataset.source = ev.source || "";
  statusEl.dataset.events = String(events);
  document.getElementById("run").textContent = ev.run ? ev.run : "";
}

function resize() {
  for (const s of strips) {
    for (const u of [s.recent, s.whole]) u.setSize({ width: width(u.root.parentElement), height: 170 });
  }
}

buildStrips();
buildSync();
buildHists();
window.addEventListener("resize", resize);
// ?life_ms=N on the page's address is passed on: shorter streams, one event each at 0.
const life = new URLSearchParams(location.search).get("life_ms");
const source = new EventSource("/events" + (life !== null ? "?life_ms=" + encodeURIComponent(life) : ""));
source.onmessage = m => { try { onEvent(JSON.parse(m.data)); } catch (e) { statusEl.textContent = "page error: " + e; } };
source.onerror = () => { if (source.readyState === EventSource.CLOSED) statusEl.textContent = "scope not reachable"; };
