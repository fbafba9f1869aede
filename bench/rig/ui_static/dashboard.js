// bench ui: the page. One websocket to the server (bench/rig/dashboard_server.py): a JSON
// "config" first, then binary chart messages (float32: columns, charts, window_s, frames, then
// per chart its minima and maxima per column, then each chart's last value), JSON "health",
// "result" and "error" messages. Commands go back as JSON. The strip charts are drawn on
// canvases by hand: one vertical min-max stroke per pixel column, joined column to column.
// A "chart" of the binary message is one series; the config names the panel (one canvas) it
// is drawn in: the quarter car has one series a panel, the full car one per corner (FL, FR,
// RL, RR in CORNER_COLORS, with a legend). window.dashboard exposes the state for tests (seq,
// last per series key, panels, stats).
"use strict";

const dashboard = {
  config: null,
  ws: null,
  seq: 0,
  last: {},
  health: null,
  charts: [],
  panels: [],
  pending: {},
  nextId: 1,
  stats: { chartHz: 0, drawMs: 0, messages: 0 },
  errors: [],
};
window.dashboard = dashboard;

const FIXED_RANGES = { damper_state: [-0.2, 3.2] };
const COLORS = ["#1d3557", "#457b9d", "#2a9d8f", "#e76f51", "#8e44ad", "#6c757d"];
const CORNER_COLORS = { FL: "#1f77b4", FR: "#ff7f0e", RL: "#2ca02c", RR: "#d62728" };

function $(id) { return document.getElementById(id); }

function el(tag, attrs, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function log(text, cls) {
  const item = el("li", { class: cls || "" }, new Date().toLocaleTimeString() + "  " + text);
  const list = $("log");
  list.insertBefore(item, list.firstChild);
  while (list.childNodes.length > 50) list.removeChild(list.lastChild);
}

function banner(text) {
  const b = $("banner");
  b.hidden = !text;
  b.textContent = text || "";
}

function send(message, resultElement) {
  if (!dashboard.ws || dashboard.ws.readyState !== WebSocket.OPEN) {
    if (resultElement) show(resultElement, false, "not connected to bench ui");
    return;
  }
  const id = dashboard.nextId++;
  message.id = id;
  if (resultElement) {
    dashboard.pending[id] = resultElement;
    resultElement.className = "result";
    resultElement.textContent = "sent…";
  }
  dashboard.ws.send(JSON.stringify(message));
}
dashboard.sendRaw = (text) => dashboard.ws.send(text);

function show(element, ok, text) {
  element.className = "result " + (ok ? "ok" : "refused");
  element.textContent = text;
}

// -- charts ----------------------------------------------------------------------------

function buildCharts(config) {
  const box = $("charts");
  box.textContent = "";
  const panels = new Map();
  dashboard.charts = config.charts.map((c) => {
    const key = c.panel || c.key;
    let panel = panels.get(key);
    if (!panel) {
      const wrap = el("div", { class: "chart", id: "chart-" + key });
      const title = el("div", { class: "title" });
      const name = el("span", {}, "");
      title.appendChild(name);
      const values = el("span", { class: "values" });
      title.appendChild(values);
      const canvas = el("canvas", { "data-key": key });
      wrap.appendChild(title);
      wrap.appendChild(canvas);
      box.appendChild(wrap);
      panel = { key, canvas, values, name, series: [], color: COLORS[panels.size % COLORS.length] };
      panels.set(key, panel);
    }
    const value = el("b", { class: "value", "data-series": c.key }, "-");
    let color = panel.color;
    if (c.legend) {  // a corner of the full car: its colour, its name and value in the legend
      color = CORNER_COLORS[c.legend] || COLORS[panel.series.length % COLORS.length];
      const item = el("span", { class: "legend" });
      item.appendChild(el("i", { style: "background:" + color }));
      item.appendChild(document.createTextNode(c.legend + " "));
      item.appendChild(value);
      panel.values.appendChild(item);
    } else {
      panel.values.appendChild(value);
    }
    const ch = { ...c, panel, value, color };
    panel.series.push(ch);
    return ch;
  });
  dashboard.panels = [...panels.values()];
  for (const panel of dashboard.panels) {  // e.g. "wheel load (WheelLoadFL/FR/RL/RR, N)"
    const first = panel.series[0];
    const legends = panel.series.map((ch) => ch.legend).filter((l) => l);
    const signal = legends.length
      ? first.signal.slice(0, -first.legend.length) + legends.join("/") : first.signal;
    panel.name.textContent = `${first.label} (${signal}${first.unit ? ", " + first.unit : ""})`;
  }
  sizeCharts();
}

function sizeCharts() {
  let columns = 600;
  for (const panel of dashboard.panels) {
    const width = Math.max(50, Math.floor(panel.canvas.clientWidth));
    panel.canvas.width = width;
    panel.canvas.height = Math.max(40, Math.floor(panel.canvas.clientHeight));
    columns = width;
  }
  send({ type: "hello", columns: Math.min(4096, columns) });
}

// One panel: its series as [ch, lo, hi], drawn over one y range.
function drawPanel(panel, drawn, windowS) {
  const canvas = panel.canvas;
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  let ymin = Infinity, ymax = -Infinity;
  for (const [, lo, hi] of drawn) {
    for (let i = 0; i < lo.length; i++) {
      if (lo[i] === lo[i]) { if (lo[i] < ymin) ymin = lo[i]; if (hi[i] > ymax) ymax = hi[i]; }
    }
  }
  ctx.fillStyle = "#55606b";
  ctx.font = "10px system-ui, sans-serif";
  if (ymin > ymax) {
    ctx.fillText("no data", w / 2 - 20, h / 2);
    return;
  }
  const fixed = FIXED_RANGES[panel.key];
  if (fixed) { ymin = fixed[0]; ymax = fixed[1]; }
  if (ymax - ymin < 1e-9) { ymin -= 0.5; ymax += 0.5; }
  const pad = (ymax - ymin) * 0.06;
  ymin -= pad; ymax += pad;
  const sy = (h - 4) / (ymax - ymin);
  const Y = (v) => 2 + (ymax - v) * sy;
  ctx.strokeStyle = "#e3e7ec";
  ctx.beginPath();
  for (let s = 1; s < windowS; s++) {
    const x = Math.round((s / windowS) * w) + 0.5;
    ctx.moveTo(x, 0); ctx.lineTo(x, h);
  }
  ctx.stroke();
  ctx.lineWidth = 1;
  for (const [ch, lo, hi] of drawn) {
    ctx.strokeStyle = ch.color;
    ctx.beginPath();
    const n = lo.length, sx = w / n;
    let pen = false;
    for (let i = 0; i < n; i++) {
      if (lo[i] !== lo[i]) { pen = false; continue; }
      const x = (i + 0.5) * sx;
      const yHi = Y(hi[i]), yLo = Y(lo[i]) + (hi[i] === lo[i] ? 0.5 : 0);
      if (pen) ctx.lineTo(x, yHi); else { ctx.moveTo(x, yHi); pen = true; }
      ctx.lineTo(x, yLo);
    }
    ctx.stroke();
  }
  ctx.fillStyle = "#55606b";
  ctx.fillText((ymax - pad).toPrecision(4), 2, 10);
  ctx.fillText((ymin + pad).toPrecision(4), 2, h - 3);
}

let drawTimeMs = 0, drawCount = 0, chartCount = 0, statsSince = performance.now();

function onCharts(buffer) {
  const a = new Float32Array(buffer);
  const columns = a[0], n = a[1], windowS = a[2];
  if (n !== dashboard.charts.length || a.length !== 4 + 2 * n * columns + n) return;
  const t0 = performance.now();
  const last = 4 + 2 * n * columns;
  const drawn = new Map(dashboard.panels.map((panel) => [panel, []]));
  for (let k = 0; k < n; k++) {
    const ch = dashboard.charts[k];
    const base = 4 + 2 * k * columns;
    drawn.get(ch.panel).push(
      [ch, a.subarray(base, base + columns), a.subarray(base + columns, base + 2 * columns)]);
    const v = a[last + k];
    dashboard.last[ch.key] = v;
    const unit = ch.unit && !ch.legend ? " " + ch.unit : "";  // a legend's unit is in the title
    ch.value.textContent = v === v ? v.toPrecision(4) + unit : "-";
    if (ch === ch.panel.series[0]) ch.panel.canvas.dataset.last = String(v);
  }
  for (const [panel, series] of drawn) drawPanel(panel, series, windowS);
  dashboard.seq += 1;
  dashboard.frames = a[3];
  drawTimeMs += performance.now() - t0;
  drawCount += 1;
  chartCount += 1;
  const now = performance.now();
  if (now - statsSince >= 1000) {
    dashboard.stats = {
      chartHz: (chartCount * 1000) / (now - statsSince),
      drawMs: drawTimeMs / Math.max(1, drawCount),
      messages: dashboard.seq,
    };
    $("refresh").textContent = dashboard.stats.chartHz.toFixed(1);
    chartCount = 0; drawCount = 0; drawTimeMs = 0; statsSince = now;
  }
}

// -- health -----------------------------------------------------------------------------

function onHealth(h) {
  dashboard.health = h;
  $("bus").textContent = h.bus;
  $("strategy").textContent = h.strategy;
  const select = $("strategy-select");  // shows the running strategy until the user picks one
  if (!select.dataset.touched && [...select.options].some((o) => o.value === h.strategy)) {
    select.value = h.strategy;
  }
  $("bus-load").textContent = (100 * h.bus_load).toFixed(1) + " %";
  $("frame-rate").textContent = h.frames_per_s.toFixed(0);
  const rec = h.recording;
  $("recording-state").textContent = rec ? `recording ${rec.frames} frames to ${rec.path}` : "";
  if (h.recording_error) show($("record-result"), false, h.recording_error);
  const body = $("nodes").tBodies[0];
  body.textContent = "";
  const e2e = $("e2e");
  e2e.textContent = "";
  for (const node of h.nodes) {
    const row = el("tr", { id: "node-" + node.name });
    row.appendChild(el("td", {}, node.name));
    if (!node.seen) {
      const td = el("td", { colspan: "7" }, "no heartbeat yet");
      row.appendChild(td);
    } else {
      const stale = node.age_s > 2;
      const state = stale ? `silent ${node.age_s.toFixed(0)} s` : node.state;
      row.appendChild(el("td", { class: "state-" + (stale ? "dead" : node.state) }, state));
      for (const key of ["rate_hz", "overruns", "lateness_us", "turnaround_ms", "rx_errors", "e2e"]) {
        row.appendChild(el("td", {}, String(node[key])));
      }
      const counters = node.e2e_counters
        .map((c) => `${c.message}: crc ${c.crc}, seq ${c.sequence}, rep ${c.repeated}, timeouts ${c.timeouts}`)
        .join("; ");
      if (counters) e2e.appendChild(el("div", { class: "small" }, `${node.name} E2E  ${counters}`));
    }
    body.appendChild(row);
  }
  $("rejected").textContent = "charted frames: " + h.rejected;
  if (h.bus_error) banner("bus: " + h.bus_error);
  else if (h.idle_s === null && h.uptime_s > 3)
    banner(`no frames on ${h.bus} yet: is a bench up on this bus?`);
  else if (h.idle_s !== null && h.idle_s > 2)
    banner(`no frames on ${h.bus} for ${h.idle_s.toFixed(0)} s: has the bench stopped?`);
  else banner("");
}

// -- controls ---------------------------------------------------------------------------

function buildControls(config) {
  const select = $("strategy-select");
  select.textContent = "";
  for (const name of config.strategies) select.appendChild(el("option", { value: name }, name));
  const body = $("params").tBodies[0];
  body.textContent = "";
  for (const p of config.params) {
    const row = el("tr", { "data-param": p.name });
    row.appendChild(el("td", { title: p.description }, p.name));
    row.appendChild(el("td", {}, p.owner));
    const cell = el("td");
    const input = el("input", {
      type: "number", step: "any", min: String(p.min), max: String(p.max),
      value: String(p.default), "aria-label": p.name, "data-param": p.name,
    });
    cell.appendChild(input);
    if (p.unit) cell.appendChild(document.createTextNode(" " + p.unit));
    row.appendChild(cell);
    row.appendChild(el("td", {}, p.range));
    const button = el("button", { type: "button" }, "Set");
    const bcell = el("td");
    bcell.appendChild(button);
    row.appendChild(bcell);
    const answer = el("td", { class: "result", "data-answer": p.name });
    row.appendChild(answer);
    button.addEventListener("click", () =>
      send({ type: "param", name: p.name, value: input.value }, answer));
    input.addEventListener("keydown", (e) => { if (e.key === "Enter") button.click(); });
    body.appendChild(row);
  }
}

function wireControls() {
  $("strategy-select").addEventListener("change", (e) => { e.target.dataset.touched = "1"; });
  $("strategy-apply").addEventListener("click", () =>
    send({ type: "strategy", name: $("strategy-select").value }, $("strategy-result")));
  $("fault-inject").addEventListener("click", () =>
    send({ type: "fault", spec: $("fault-spec").value }, $("fault-result")));
  $("fault-spec").addEventListener("keydown", (e) => { if (e.key === "Enter") $("fault-inject").click(); });
  $("fault-clear").addEventListener("click", () =>
    send({ type: "fault", spec: "clear" }, $("fault-result")));
  const stamp = new Date().toISOString().replace(/[-:]/g, "").replace("T", "-").slice(0, 15);
  $("record-path").value = `dashboard-${stamp}.blf`;
  $("record-start").addEventListener("click", () =>
    send({ type: "record_start", path: $("record-path").value }, $("record-result")));
  $("record-stop").addEventListener("click", () =>
    send({ type: "record_stop" }, $("record-result")));
  let resizeTimer = null;
  window.addEventListener("resize", () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(sizeCharts, 200);
  });
}

// -- the connection ---------------------------------------------------------------------

function onText(text) {
  let m;
  try { m = JSON.parse(text); } catch (e) { log("bad message from the server", "error"); return; }
  if (m.type === "config") {
    dashboard.config = m;
    $("bus").textContent = m.bus;
    buildCharts(m);
    buildControls(m);
  } else if (m.type === "health") {
    onHealth(m);
  } else if (m.type === "result") {
    const target = dashboard.pending[m.id];
    delete dashboard.pending[m.id];
    if (target) show(target, m.ok, m.text);
    else if (m.action === "fault") show($("fault-result"), m.ok, m.text);
    log(m.text, m.ok ? "ok" : "refused");
  } else if (m.type === "error") {
    dashboard.errors.push(m.text);
    log("error: " + m.text, "error");
  }
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${scheme}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  dashboard.ws = ws;
  ws.onopen = () => banner("");
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") onText(ev.data);
    else onCharts(ev.data);
  };
  ws.onclose = () => {
    banner("disconnected from bench ui; reconnecting…");
    setTimeout(connect, 2000);
  };
}

wireControls();
connect();
