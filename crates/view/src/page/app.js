// labelfuse view: draws the scene once, then frames as the slider picks
// them: a finished run's (replay), or a live session's last HISTORY scans,
// following the newest as it comes (over server-sent events) until the
// slider is moved back. No library, nothing loaded from elsewhere.
//
// Test hooks: `window.labelfuseView` holds the page's state (mode, scan
// shown, whether it follows the newest, tracks drawn, the details shown,
// node states and the map latencies measured).
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const TAIL = 10; // scans of history behind each consensus track
const LATENCIES = 10000; // map latencies kept for the figures
const HISTORY = 600; // scans of each source a live page keeps (as the server does)

const view = (window.labelfuseView = {
  mode: null,
  zoom: 1,
  ready: false,
  source: null,
  scan: null,
  tracksDrawn: 0,
  framesDrawn: 0,
  nodes: {},
  latencies: [],
  lagged: 0,
  following: true,
  newest: null,
  details: null,
  measurementsDrawn: 0,
});

const $ = (id) => document.getElementById(id);
const el = (name, attrs, parent) => {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
};

let scene = null;
let layers = {};
let unit = 1; // metres per screen pixel, roughly: sizes marks and text

// Each label's colour comes with its track, from the label itself (the
// server's labelfuse::io::colour): the same on every load and in
// tracks.svg. Remembered for the tails of tracks no longer drawn.
const colours = new Map();
function colour(label, given) {
  if (label == null) return "#555";
  if (given) colours.set(label, given);
  return colours.get(label) ?? "#555";
}
// Each sensor's tracks and reports in a colour and a shape of its own, so
// that three sensors' tracks on one target stay apart (24 sensors before
// a pair repeats).
const SENSOR_COLOURS = ["#6b7fd7", "#d77f6b", "#5fae8a", "#b46bd7", "#c9a43a", "#4fa3c7"];
const sensorColour = (id) => SENSOR_COLOURS[(id - 1) % SENSOR_COLOURS.length];
const SHAPES = ["circle", "square", "diamond", "triangle", "down", "hexagon", "star", "plus"];
const SHAPE_SIGNS = { circle: "○", square: "□", diamond: "◇", triangle: "△", down: "▽", hexagon: "⬡", star: "☆", plus: "✚" };
const sensorShape = (id) => SHAPES[(id - 1) % SHAPES.length];
// The SVG path of `shape` of radius r about (x, y).
function shapePath(shape, x, y, r) {
  const poly = (n, r0, turn, inner) => {
    const pts = [];
    for (let i = 0; i < n * (inner ? 2 : 1); i++) {
      const a = turn + (i * Math.PI) / (inner ? n : n / 2);
      const rr = inner && i % 2 ? r0 * inner : r0;
      pts.push(`${x + rr * Math.sin(a)},${y - rr * Math.cos(a)}`);
    }
    return `M ${pts.join(" L ")} Z`;
  };
  switch (shape) {
    case "square": return poly(4, r * 1.15, Math.PI / 4);
    case "diamond": return poly(4, r * 1.2, 0);
    case "triangle": return poly(3, r * 1.25, 0);
    case "down": return poly(3, r * 1.25, Math.PI);
    case "hexagon": return poly(6, r, 0);
    case "star": return poly(5, r * 1.3, 0, 0.45);
    case "plus": return `M ${x - r},${y} L ${x + r},${y} M ${x},${y - r} L ${x},${y + r}`;
    default: return `M ${x - r},${y} a ${r},${r} 0 1 0 ${2 * r},0 a ${r},${r} 0 1 0 ${-2 * r},0 Z`;
  }
}
const hidden = new Set(); // sensors whose tracks and reports are not drawn

// World (y up) to SVG (y down): y is negated, the viewBox is in metres.
const sx = (x) => x;
const sy = (y) => -y;

function niceStep(span) {
  const raw = span / 8;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

// The map's view: `home` shows the whole region, `box` is what is shown
// (SVG viewBox, metres), changed by the wheel (zoom about the pointer), a
// drag (pan) and the reset button. Marks and text keep their size on
// screen; ellipses are to scale, so zooming in shows them.
let home = null;
let box = null;
let homeUnit = 1;
let lastDraw = null; // the arguments of the last drawFrame, redrawn on zoom
const MAX_ZOOM = 2000;

function setBox(b) {
  box = b;
  $("map").setAttribute("viewBox", b.join(" "));
  unit = homeUnit * (b[2] / home[2]);
  view.zoom = home[2] / b[2];
  drawDecor();
  if (lastDraw) drawFrame(...lastDraw);
}

// The point of the map under a pointer event, in SVG user units.
function pointAt(e) {
  const map = $("map");
  const p = map.createSVGPoint();
  p.x = e.clientX;
  p.y = e.clientY;
  return p.matrixTransform(map.getScreenCTM().inverse());
}

function zoomAt(p, factor) {
  const w = Math.min(home[2], Math.max(home[2] / MAX_ZOOM, box[2] * factor));
  const f = w / box[2];
  setBox([p.x - (p.x - box[0]) * f, p.y - (p.y - box[1]) * f, box[2] * f, box[3] * f]);
}

function enableZoomAndPan() {
  const map = $("map");
  map.addEventListener("wheel", (e) => {
    e.preventDefault();
    zoomAt(pointAt(e), e.deltaY < 0 ? 1 / 1.25 : 1.25);
  }, { passive: false });
  let drag = null;
  map.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY, box: box.slice(), perPixel: 1 / map.getScreenCTM().a };
    map.classList.add("dragging");
    // Keeps the drag when the pointer leaves the map (a synthetic event
    // has no pointer to capture).
    try {
      map.setPointerCapture(e.pointerId);
    } catch {}
  });
  map.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const [dx, dy] = [(e.clientX - drag.x) * drag.perPixel, (e.clientY - drag.y) * drag.perPixel];
    setBox([drag.box[0] - dx, drag.box[1] - dy, drag.box[2], drag.box[3]]);
  });
  const end = () => {
    drag = null;
    map.classList.remove("dragging");
  };
  map.addEventListener("pointerup", end);
  map.addEventListener("pointercancel", end);
  $("reset-view").onclick = () => setBox(home.slice());
}

function drawScene() {
  const map = $("map");
  const [x0, x1, y0, y1] = scene.region;
  const w = x1 - x0, h = y1 - y0, pad = 0.05 * Math.max(w, h);
  // Room left of the region for the y ticks, and right of it for a sensor's
  // name on its edge.
  home = [x0 - 1.5 * pad, -y1 - pad, w + 3.5 * pad, h + 2 * pad];
  homeUnit = Math.max(w, h) / 800;
  map.replaceChildren();
  el("g", { id: "decor-grid" }, map);
  el("rect", { class: "region", x: sx(x0), y: sy(y1), width: w, height: h }, map);
  const truth = el("g", { id: "truth" }, map);
  for (const path of scene.truth) {
    el("polyline", { class: "truth", points: path.map(([x, y]) => `${sx(x)},${sy(y)}`).join(" ") }, truth);
  }
  // Fields of view as sectors, clipped to the region.
  const clip = el("clipPath", { id: "region-clip" }, el("defs", {}, map));
  el("rect", { x: sx(x0), y: sy(y1), width: w, height: h }, clip);
  const views = el("g", { id: "fields-of-view", "clip-path": "url(#region-clip)" }, map);
  for (const s of scene.sensors) {
    if (s.position && s.field_of_view) el("path", { class: "fov", "data-sensor": s.id, d: sectorPath(s.position, s.field_of_view) }, views);
  }
  el("g", { id: "sensors" }, map);
  el("g", { id: "truth-now" }, map);
  layers = {
    measurements: el("g", { id: "measurements" }, map),
    local: el("g", { id: "local" }, map),
    tails: el("g", { id: "tails" }, map),
    tracks: el("g", { id: "tracks" }, map),
  };
  const legend = $("sensor-legend");
  legend.replaceChildren();
  for (const s of scene.sensors) {
    const item = document.createElement("label");
    const box = document.createElement("input");
    box.type = "checkbox";
    box.checked = true;
    box.dataset.sensor = s.id;
    box.onchange = () => {
      if (box.checked) hidden.delete(s.id);
      else hidden.add(s.id);
      redrawLast();
    };
    item.append(box, ` ${SHAPE_SIGNS[sensorShape(s.id)]} ${s.id}`);
    item.style.color = sensorColour(s.id);
    legend.appendChild(item);
  }
  $("title").textContent = `labelfuse · ${scene.name}`;
  const select = $("source");
  select.replaceChildren();
  for (const s of scene.sources) {
    const o = document.createElement("option");
    o.value = o.textContent = s;
    select.appendChild(o);
  }
  view.source = scene.sources[0] || null;
  setBox(home.slice());
}

// What is sized on screen, not in metres: the grid's ticks and the
// sensors' marks and names, drawn again at every zoom.
function drawDecor() {
  const [x0, x1, y0, y1] = scene.region;
  const grid = $("decor-grid");
  grid.replaceChildren();
  const step = niceStep(Math.max(x1 - x0, y1 - y0) * (box[2] / home[2]));
  const fs = 11 * unit;
  // Only the lines in view (zoomed in, the region has thousands), with
  // their ticks at the region's edge, or at the view's when it is off screen.
  const [vx0, vx1] = [Math.max(x0, box[0]), Math.min(x1, box[0] + box[2])];
  const [vy0, vy1] = [Math.max(y0, -(box[1] + box[3])), Math.min(y1, -box[1])];
  const tickY = Math.min(sy(y0), box[1] + box[3] - 16 * unit) + 14 * unit;
  const tickX = Math.max(sx(x0), box[0] + 40 * unit) - 5 * unit;
  for (let x = Math.ceil(vx0 / step) * step; x <= vx1; x += step) {
    el("line", { x1: sx(x), x2: sx(x), y1: sy(y0), y2: sy(y1) }, grid);
    el("text", { x: sx(x), y: tickY, "font-size": fs, "text-anchor": "middle" }, grid).textContent = `${+x.toFixed(6)}`;
  }
  for (let y = Math.ceil(vy0 / step) * step; y <= vy1; y += step) {
    el("line", { x1: sx(x0), x2: sx(x1), y1: sy(y), y2: sy(y) }, grid);
    el("text", { x: tickX, y: sy(y) + 4 * unit, "font-size": fs, "text-anchor": "end" }, grid).textContent = `${+y.toFixed(6)}`;
  }
  const sensors = $("sensors");
  sensors.replaceChildren();
  for (const s of scene.sensors) {
    if (!s.position) continue;
    const [x, y] = s.position, r = 12 * unit;
    el("polygon", { class: "sensor", "data-sensor": s.id, points: `${sx(x)},${sy(y) - r} ${sx(x) - r},${sy(y) + r * 0.7} ${sx(x) + r},${sy(y) + r * 0.7}` }, sensors);
    el("text", { class: "sensor-label label", x: sx(x) + 1.3 * r, y: sy(y) + 0.4 * r, "font-size": 12 * unit }, sensors).textContent = `sensor ${s.id}`;
  }
}

// One source's frame with tails (arrays of [x, y] per label) and the
// sensors' local frames behind it.
function drawFrame(frame, tails, locals) {
  lastDraw = [frame, tails, locals];
  layers.tracks.replaceChildren();
  layers.tails.replaceChildren();
  layers.local.replaceChildren();
  drawn.length = 0;
  if ($("show-sensors").checked) {
    for (const f of locals) {
      const id = Number(f.source.split("/")[1]);
      if (hidden.has(id)) continue;
      const c = sensorColour(id), shape = sensorShape(id);
      const g = el("g", { class: "local", "data-sensor": id, "data-shape": shape }, layers.local);
      for (const t of f.tracks) {
        const [x, y] = [sx(t.x[0]), sy(t.x[1])];
        const one = el("g", { "data-track": drawn.length }, g);
        drawn.push({ source: f.source, t });
        if (t.ellipse) el("ellipse", { ...ellipseAttrs(t, x, y), stroke: c }, one);
        el("path", { class: "mark", d: shapePath(shape, x, y, 7 * unit), stroke: c }, one);
      }
    }
  }
  for (const t of frame ? frame.tracks : []) colour(t.label, t.colour);
  for (const [label, points] of tails) {
    if (points.length < 2) continue;
    el("polyline", { class: "tail", stroke: colour(label), points: points.map(([x, y]) => `${sx(x)},${sy(y)}`).join(" ") }, layers.tails);
  }
  let n = 0;
  for (const t of frame ? frame.tracks : []) {
    const c = colour(t.label, t.colour);
    const g = el("g", { class: "track", "data-label": t.label ?? "", "data-track": drawn.length }, layers.tracks);
    drawn.push({ source: frame.source, t });
    const [x, y] = [sx(t.x[0]), sy(t.x[1])];
    if (t.ellipse) el("ellipse", { ...ellipseAttrs(t, x, y), fill: c, stroke: c }, g);
    el("circle", { class: "mark", cx: x, cy: y, r: 5 * unit, fill: c }, g);
    if (t.label != null) {
      el("text", { class: "label", x: x + 8 * unit, y: y - 8 * unit, "font-size": 12 * unit, fill: c }, g).textContent = t.label;
    }
    n += 1;
  }
  drawMeasurements(frame);
  // Where each true target is at this scan (its path is drawn whole).
  const now = $("truth-now");
  now.replaceChildren();
  if (frame && scene.truth_from && Number.isFinite(frame.time)) {
    scene.truth.forEach((path, i) => {
      // By time, not scan number: on own clocks a frame is a fusion instant.
      const p = path[Math.round(frame.time / scene.period_s) - scene.truth_from[i]];
      if (p) el("rect", { class: "truth-now", x: sx(p[0]) - 4 * unit, y: sy(p[1]) - 4 * unit, width: 8 * unit, height: 8 * unit }, now);
    });
  }
  view.truthMarked = now.childElementCount;
  $("empty").hidden = frame != null;
  view.tracksDrawn = n;
  view.scan = frame ? frame.scan : null;
  view.framesDrawn += 1;
  $("f-scan").textContent = frame ? frame.scan : "–";
  $("f-time").textContent = frame && Number.isFinite(frame.time) ? `${frame.time.toFixed(1)} s` : "–";
  $("f-tracks").textContent = frame ? (frame.gap ? "not fused (gap)" : n) : "–";
  // At a fusion instant (sensors on their own clocks) each input with the
  // age of the posterior it gave.
  const ages = frame && frame.ages && frame.ages.length === frame.contributors.length ? frame.ages : null;
  $("f-scan-label").textContent = ages ? "instant" : "scan";
  $("f-contributors").textContent =
    frame && frame.contributors.length
      ? frame.contributors.map((c, i) => (ages ? `${c} (${age(ages[i])})` : c)).join(", ")
      : "–";
  showDetails();
}

function ellipseAttrs(t, x, y) {
  // The SVG y axis points down, so a counter-clockwise world angle is a
  // clockwise (negative) SVG rotation.
  const deg = (-t.ellipse.angle * 180) / Math.PI;
  return { cx: x, cy: y, rx: t.ellipse.a, ry: t.ellipse.b, transform: `rotate(${deg} ${x} ${y})` };
}

const redrawLast = () => {
  if (lastDraw) drawFrame(...lastDraw);
};

// ---- the scan's measurements, each shown sensor's in its colour

// The last of `times` at or before t (a scan's reports belong to the frame
// at its time or after it), or -1.
function scanAt(times, t) {
  let lo = 0, hi = times.length - 1, at = -1;
  const eps = 1e-6 * scene.period_s;
  while (lo <= hi) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t + eps) (at = mid), (lo = mid + 1);
    else hi = mid - 1;
  }
  return at;
}

function drawMeasurements(frame) {
  const g = layers.measurements;
  g.replaceChildren();
  view.measurementsDrawn = 0;
  const on = $("show-measurements").checked;
  $("measurements-note").textContent = on && scene.measurements_note ? `(${scene.measurements_note})` : "";
  if (!on || !frame) return;
  for (const m of scene.measurements) {
    if (hidden.has(m.sensor)) continue;
    // A placeholder frame (no frame at the scan) has no time: its scan.
    const k = Number.isFinite(frame.time) ? scanAt(m.times, frame.time) : frame.scan;
    const r = 3.5 * unit, c = sensorColour(m.sensor);
    for (const [x, y] of m.points[k] ?? []) {
      el("path", { class: "z", "data-sensor": m.sensor, d: `M ${sx(x) - r},${sy(y) - r} L ${sx(x) + r},${sy(y) + r} M ${sx(x) - r},${sy(y) + r} L ${sx(x) + r},${sy(y) - r}`, stroke: c }, g);
      view.measurementsDrawn += 1;
    }
  }
}

// ---- a track's details, on hover (or kept by a click)

const drawn = []; // what each drawn `data-track` index is: {source, t}
let chosen = null; // {source, label}: kept by a click, followed scan to scan
let pointed = null; // {source, t}: under the pointer

function enableDetails() {
  const map = $("map");
  const trackAt = (e) => {
    const g = e.target.closest && e.target.closest("[data-track]");
    return g ? drawn[Number(g.dataset.track)] : null;
  };
  map.addEventListener("mouseover", (e) => {
    pointed = trackAt(e);
    showDetails();
  });
  map.addEventListener("mouseleave", () => {
    pointed = null;
    showDetails();
  });
  // The end of a drag is not a click on what it ends over.
  let down = null, dragEnded = -Infinity;
  map.addEventListener("pointerdown", (e) => (down = [e.clientX, e.clientY]));
  map.addEventListener("pointerup", (e) => {
    if (down && Math.hypot(e.clientX - down[0], e.clientY - down[1]) > 4) dragEnded = performance.now();
    down = null;
  });
  map.addEventListener("click", (e) => {
    if (performance.now() - dragEnded < 300) return;
    const d = trackAt(e);
    chosen = d && d.t.label != null ? { source: d.source, label: d.t.label } : null;
    showDetails();
  });
}

const num = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d) : "–");

function showDetails() {
  let d = pointed, note = "click to keep";
  if (!d && chosen) {
    const at = drawn.find((x) => x.source === chosen.source && x.t.label === chosen.label);
    d = at || null;
    note = at ? "kept: click elsewhere on the map to let go" : `${chosen.label} is not in this scan`;
  }
  for (const g of document.querySelectorAll("#tracks .track.chosen")) g.classList.remove("chosen");
  if (chosen) {
    for (const g of document.querySelectorAll(`#tracks .track[data-label="${chosen.label}"]`)) g.classList.add("chosen");
  }
  const box = $("details");
  box.hidden = !d && !chosen;
  view.details = d ? { source: d.source, label: d.t.label, r: d.t.r, x: d.t.x, cov: d.t.cov ?? null, sources: d.t.sources ?? [] } : null;
  $("details-hint").textContent = note;
  if (!d) {
    $("details-title").textContent = chosen ? chosen.label : "";
    $("details-list").replaceChildren();
    $("details-cov").tBodies[0].replaceChildren();
    return;
  }
  const t = d.t;
  $("details-title").textContent = `${t.label ?? "(unlabelled)"} · ${d.source}`;
  const rows = [
    ["existence", num(t.r, 3)],
    ["position", `${num(t.x[0])}, ${num(t.x[1])} m`],
    ["velocity", `${num(t.x[2], 2)}, ${num(t.x[3], 2)} m/s (${num(Math.hypot(t.x[2], t.x[3]), 2)} m/s)`],
  ];
  if (t.cov) rows.push(["σ position", `${num(Math.sqrt(t.cov[0][0]), 2)}, ${num(Math.sqrt(t.cov[1][1]), 2)} m`]);
  if (t.sources && t.sources.length) rows.push(["sources", t.sources.join(", ")]);
  const list = $("details-list");
  list.replaceChildren();
  for (const [k, v] of rows) {
    const dt = document.createElement("dt"), dd = document.createElement("dd");
    dt.textContent = k;
    dd.textContent = v;
    list.append(dt, dd);
  }
  const body = $("details-cov").tBodies[0];
  body.replaceChildren();
  const NAMES = ["px", "py", "vx", "vy"];
  const cell = (tr, tag, text) => {
    const c = document.createElement(tag);
    c.textContent = text;
    tr.appendChild(c);
  };
  if (t.cov) {
    const head = document.createElement("tr");
    cell(head, "th", "cov");
    for (const n of NAMES) cell(head, "th", n);
    body.appendChild(head);
  }
  for (const [i, row] of (t.cov ?? []).entries()) {
    const tr = document.createElement("tr");
    cell(tr, "th", NAMES[i]);
    for (const v of row) {
      const td = document.createElement("td");
      td.textContent = Math.abs(v) >= 1e4 || (v !== 0 && Math.abs(v) < 1e-3) ? v.toExponential(2) : v.toFixed(3);
      tr.appendChild(td);
    }
    body.appendChild(tr);
  }
}

// A posterior's age at an instant; negative within the fusion's tolerance
// (a posterior just after the instant).
const age = (a) => (a < 0 ? `${(-a).toFixed(2)} s after` : `${a.toFixed(2)} s old`);

function quantile(xs, q) {
  if (!xs.length) return null;
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.ceil(q * s.length) - 1)];
}
const ms = (v) => (v == null ? "–" : v < 1 ? `${(v * 1000).toFixed(0)} µs` : `${v.toFixed(1)} ms`);

function drawNodes(nodes) {
  const body = $("nodes").tBodies[0];
  body.replaceChildren();
  let refused = 0;
  for (const n of nodes) {
    // `since`: when this page first drew the node in its state (ms since
    // the Unix epoch), so that a test can time a state change from its cause.
    const was = view.nodes[n.name];
    const since = was && was.state === n.state ? was.since : Date.now();
    view.nodes[n.name] = { state: n.state, pid: n.pid, since };
    if (n.name.startsWith("sensor/")) {
      const mark = document.querySelector(`#sensors polygon[data-sensor="${n.name.slice(7)}"]`);
      if (mark) mark.classList.toggle("dead", n.state === "dead");
    }
    refused += n.refused;
    const tr = document.createElement("tr");
    tr.dataset.node = n.name;
    tr.dataset.state = n.state;
    if (n.state === "dead") tr.className = "dead";
    const cells = [n.name, n.state, n.pid ?? "–", n.scans, n.rate_hz.toFixed(1), n.refused];
    cells.forEach((v, i) => {
      const td = document.createElement("td");
      td.textContent = v;
      if (i === 1) td.className = `state state-${n.state}`;
      tr.appendChild(td);
    });
    body.appendChild(tr);
  }
  $("f-refused").textContent = refused;
  const fusion = nodes.find((n) => n.name === view.source);
  if (fusion) {
    // The node's quantiles are the upper edges of its histogram's buckets:
    // bounds, not values (two runs read the same edge).
    $("f-latency").textContent = fusion.p50_us == null ? "–" : `p50 < ${ms(fusion.p50_us / 1000)} · p99 < ${ms(fusion.p99_us / 1000)}`;
    $("f-misses").textContent = fusion.deadline_misses;
  }
}

// ---- frames by scan, shown by the slider (replay and live alike)

const index = new Map(); // source -> Map(scan -> frame), in scan order
const lastScan = new Map(); // source -> its newest scan
const slider = () => $("scan");

function framesOf(source) {
  if (!index.has(source)) index.set(source, new Map());
  return index.get(source);
}

// A frame kept: a scan not after the source's last means the network was
// started again (its labels are new ones even where they read the same),
// and past HISTORY scans the oldest goes.
function keep(f, limit) {
  const frames = framesOf(f.source);
  if (lastScan.has(f.source) && f.scan <= lastScan.get(f.source)) frames.clear();
  frames.set(f.scan, f);
  lastScan.set(f.source, f.scan);
  if (limit && frames.size > limit) frames.delete(frames.keys().next().value);
}

// A sensor's frame to draw behind `frame`: the one of the same scan and
// time, else its latest at or before the frame's time (on own clocks a
// fusion instant and a sensor's scans are numbered apart).
function localAt(id, frame) {
  const frames = index.get(`sensor/${id}`);
  if (!frames) return null;
  const same = frames.get(frame.scan);
  if (same && (!Number.isFinite(frame.time) || same.time === frame.time)) return same;
  let best = null;
  for (const f of frames.values()) {
    if (f.time <= frame.time + 1e-9) best = f;
    else break;
  }
  return best;
}

// Draws the shown source at the slider's scan, with tails over the
// TAIL scans up to it, and the address following what is shown.
function show() {
  const scan = Number(slider().value);
  const frames = index.get(view.source) || new Map();
  const tails = new Map();
  for (let k = scan - TAIL + 1; k <= scan; k++) {
    for (const t of frames.get(k)?.tracks ?? []) {
      if (t.label == null) continue;
      if (!tails.has(t.label)) tails.set(t.label, []);
      tails.get(t.label).push([t.x[0], t.x[1]]);
    }
  }
  const frame = frames.get(scan) || null;
  const current = new Set((frame?.tracks ?? []).map((t) => t.label));
  for (const label of [...tails.keys()]) if (!current.has(label)) tails.delete(label);
  const shown = frame || (scene.mode === "live" && !frames.size ? null : { source: view.source, scan, time: NaN, tracks: [], contributors: [], gap: false });
  const locals = shown ? scene.sensors.map((s) => localAt(s.id, shown)).filter(Boolean) : [];
  drawFrame(shown, tails, locals);
  followAddress();
}

// The address follows what is shown, so that it can be sent to someone (a
// live page following the newest scan leaves the scan out).
function followAddress() {
  const p = new URLSearchParams(location.search);
  if (scene.mode === "live" && view.following) p.delete("scan");
  else p.set("scan", slider().value);
  if (view.source) p.set("source", view.source);
  for (const [key, on] of [["sensors", $("show-sensors").checked], ["measurements", $("show-measurements").checked]]) {
    if (on) p.set(key, "1");
    else p.delete(key);
  }
  history.replaceState(null, "", `?${p}`);
}

// The slider's range: the shown source's first and last scans kept.
function setRange() {
  const frames = index.get(view.source);
  if (!frames || !frames.size) return;
  slider().min = frames.keys().next().value;
  slider().max = lastScan.get(view.source);
}

// Play steps the slider on at the chosen speed; at the end it stops (a
// live page then follows the newest scan again).
function enablePlay(atEnd) {
  let timer = null;
  const play = $("play");
  play.onclick = () => {
    if (timer) {
      clearInterval(timer);
      timer = null;
      play.textContent = "play";
      return;
    }
    play.textContent = "pause";
    if (Number(slider().value) >= Number(slider().max)) slider().value = slider().min;
    timer = setInterval(() => {
      slider().value = Number(slider().value) + 1;
      show();
      if (Number(slider().value) >= Number(slider().max)) {
        play.onclick();
        atEnd();
      }
    }, 1000 / Number($("speed").value));
  };
  // A new speed takes effect at once while playing.
  $("speed").onchange = () => {
    if (timer) {
      play.onclick();
      play.onclick();
    }
  };
}

// ---- live: frames over server-sent events, drawn once per animation frame

function live() {
  let pending = false;
  let health = [];
  // `?scan=k`: look back at scan k once it is here (if it is still kept).
  let wanted = new URLSearchParams(location.search).get("scan");
  if (wanted != null) view.following = false;
  $("scan-controls").hidden = false;
  const status = () => {
    const newest = lastScan.get(view.source);
    view.newest = newest ?? null;
    $("mode").textContent = view.following
      ? `live · the last ${HISTORY} scans kept: move the slider to look back`
      : `live · looking back at scan ${slider().value}, the newest is ${newest}`;
    $("to-live").hidden = view.following;
  };
  const redraw = () => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      setRange();
      if (wanted != null && index.get(view.source)?.has(Number(wanted))) {
        slider().value = wanted;
        wanted = null;
      }
      if (view.following) slider().value = slider().max;
      show();
      status();
      drawNodes(health);
      // Drawn: the DOM holds the frame, painted right after this callback.
      const frame = view.following ? index.get(view.source)?.get(lastScan.get(view.source)) : null;
      if (frame && frame.sent_ns && !frame.measured) {
        frame.measured = true;
        const lat = performance.timeOrigin + performance.now() - frame.sent_ns / 1e6;
        view.latencies.push(lat);
        if (view.latencies.length > LATENCIES) view.latencies.shift();
        const recent = view.latencies.slice(-600);
        $("f-map-latency").textContent = `p50 ${ms(quantile(recent, 0.5))} · p99 ${ms(quantile(recent, 0.99))}`;
      }
    });
  };
  const follow = (on) => {
    view.following = on;
    redraw();
  };
  slider().oninput = () => follow(Number(slider().value) >= Number(slider().max));
  $("to-live").onclick = () => follow(true);
  enablePlay(() => follow(true));
  $("source").onchange = (e) => {
    view.source = e.target.value;
    redraw();
  };
  $("show-sensors").onchange = $("show-measurements").onchange = redraw;
  const events = new EventSource("events");
  // `latest`: a frame kept from before this page connected, drawn but not timed.
  const onFrame = (e) => {
    const f = JSON.parse(e.data);
    if (e.type === "latest") f.measured = true;
    keep(f, HISTORY);
    redraw();
  };
  events.addEventListener("frame", onFrame);
  events.addEventListener("latest", onFrame);
  events.addEventListener("health", (e) => {
    health = JSON.parse(e.data);
    redraw();
  });
  events.addEventListener("lagged", (e) => {
    view.lagged += Number(e.data);
    $("note").textContent = `this page fell behind and skipped ${view.lagged} events`;
  });
  events.onerror = () => {
    $("note").textContent = "connection to labelfuse view lost; retrying…";
  };
  events.onopen = () => {
    $("note").textContent = "";
  };
  view.ready = true;
}

// ---- replay: the whole run at once, a scan slider

async function replay() {
  const run = await (await fetch("run.json")).json();
  for (const f of run.frames) keep(f);
  $("mode").textContent = `replay · scans ${run.scans[0]}–${run.scans[1]}`;
  $("scan-controls").hidden = false;
  for (const e of document.querySelectorAll(".live-only")) e.hidden = true;
  slider().min = run.scans[0];
  slider().max = run.scans[1];
  const params = new URLSearchParams(location.search);
  const notes = [];
  if (params.has("source")) {
    const asked = params.get("source");
    if (index.has(asked)) {
      view.source = asked;
      $("source").value = view.source;
    } else {
      notes.push(`This file has no source “${asked}” (it has ${[...index.keys()].filter((k) => !k.startsWith("sensor/")).join(", ") || "none"}): showing ${view.source}.`);
    }
  }
  if (params.has("sensors") && run.sensors.length === 0) {
    notes.push("This file has no sensors' local tracks (a fusion node's consensus file holds only its consensus; simulate's estimates.jsonl has them).");
    $("sensor-legend").hidden = true;
  }
  $("note").textContent = notes.join(" ");
  view.notes = notes;
  slider().value = params.has("scan") ? params.get("scan") : run.scans[0];
  // A finished run has no nodes to watch.
  $("nodes").hidden = $("nodes-title").hidden = true;
  slider().oninput = show;
  $("source").onchange = (e) => {
    view.source = e.target.value;
    show();
  };
  $("show-sensors").onchange = $("show-measurements").onchange = show;
  enablePlay(() => {});
  show();
  view.ready = true;
}

async function main() {
  // `?sensors=1` opens with the sensors' local tracks shown, and
  // `?measurements=1` with the scan's measurements.
  const params = new URLSearchParams(location.search);
  $("show-sensors").checked = params.has("sensors");
  $("show-measurements").checked = params.has("measurements");
  scene = await (await fetch("scene.json")).json();
  view.mode = scene.mode;
  drawScene();
  enableZoomAndPan();
  enableDetails();
  if (scene.mode === "live") live();
  else await replay();
}

main().catch((e) => {
  $("note").textContent = `cannot start: ${e}`;
  view.error = String(e);
});

// The SVG path of a field of view seen from `[px, py]`: the outer arc from
// one edge to the other, back along the inner arc (or through the sensor).
function sectorPath([px, py], f) {
  const at = (range, a) => `${sx(px + range * Math.cos(a))},${sy(py + range * Math.sin(a))}`;
  if (f.half_angle >= Math.PI) {
    const ring = (r) => r > 0 ? `M ${at(r, 0)} A ${r} ${r} 0 1 0 ${at(r, Math.PI)} A ${r} ${r} 0 1 0 ${at(r, 0)} Z` : "";
    return `${ring(f.max_range)} ${ring(f.min_range)}`;
  }
  const a0 = f.orientation - f.half_angle, a1 = f.orientation + f.half_angle;
  const large = 2 * f.half_angle > Math.PI ? 1 : 0;
  // y is flipped on the page: counter-clockwise in the plane stays
  // counter-clockwise on screen, which is SVG's sweep 0.
  let d = `M ${at(f.min_range, a0)} L ${at(f.max_range, a0)} A ${f.max_range} ${f.max_range} 0 ${large} 0 ${at(f.max_range, a1)}`;
  d += f.min_range > 0 ? ` L ${at(f.min_range, a1)} A ${f.min_range} ${f.min_range} 0 ${large} 1 ${at(f.min_range, a0)} Z` : " Z";
  return d;
}
