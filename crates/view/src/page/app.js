// labelfuse view: draws the scene once, then frames as they come (live,
// over server-sent events) or as the slider picks them (replay). No
// library, nothing loaded from elsewhere.
//
// Test hooks: `window.labelfuseView` holds the page's state (mode, scan
// shown, tracks drawn, node states and the map latencies measured).
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const TAIL = 10; // scans of history behind each consensus track
const LATENCIES = 10000; // map latencies kept for the figures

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
const SENSOR_COLOURS = ["#6b7fd7", "#d77f6b", "#5fae8a", "#b46bd7", "#c9a43a", "#4fa3c7"];
const sensorColour = (id) => SENSOR_COLOURS[(id - 1) % SENSOR_COLOURS.length];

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
    local: el("g", { id: "local" }, map),
    tails: el("g", { id: "tails" }, map),
    tracks: el("g", { id: "tracks" }, map),
  };
  const legend = $("sensor-legend");
  legend.replaceChildren();
  for (const s of scene.sensors) {
    const item = document.createElement("span");
    item.textContent = `○ ${s.id}`;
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
  if ($("show-sensors").checked) {
    for (const f of locals) {
      const id = Number(f.source.split("/")[1]);
      const g = el("g", { class: "local", "data-sensor": id }, layers.local);
      for (const t of f.tracks) {
        el("circle", { cx: sx(t.x[0]), cy: sy(t.x[1]), r: 7 * unit, stroke: sensorColour(id) }, g);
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
    const g = el("g", { class: "track", "data-label": t.label ?? "" }, layers.tracks);
    const [x, y] = [sx(t.x[0]), sy(t.x[1])];
    if (t.ellipse) {
      // The SVG y axis points down, so a counter-clockwise world angle is
      // a clockwise (negative) SVG rotation.
      const deg = (-t.ellipse.angle * 180) / Math.PI;
      el("ellipse", { cx: x, cy: y, rx: t.ellipse.a, ry: t.ellipse.b, transform: `rotate(${deg} ${x} ${y})`, fill: c, stroke: c }, g);
    }
    el("circle", { class: "mark", cx: x, cy: y, r: 5 * unit, fill: c }, g);
    if (t.label != null) {
      el("text", { class: "label", x: x + 8 * unit, y: y - 8 * unit, "font-size": 12 * unit, fill: c }, g).textContent = t.label;
    }
    n += 1;
  }
  // Where each true target is at this scan (its path is drawn whole).
  const now = $("truth-now");
  now.replaceChildren();
  if (frame && scene.truth_from) {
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
  $("f-time").textContent = frame ? `${frame.time.toFixed(1)} s` : "–";
  $("f-tracks").textContent = frame ? (frame.gap ? "not fused (gap)" : n) : "–";
  // At a fusion instant (sensors on their own clocks) each input with the
  // age of the posterior it gave.
  const ages = frame && frame.ages && frame.ages.length === frame.contributors.length ? frame.ages : null;
  $("f-scan-label").textContent = ages ? "instant" : "scan";
  $("f-contributors").textContent =
    frame && frame.contributors.length
      ? frame.contributors.map((c, i) => (ages ? `${c} (${age(ages[i])})` : c)).join(", ")
      : "–";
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

// ---- live: frames over server-sent events, drawn once per animation frame

function live() {
  const latest = new Map(); // source -> frame
  const tails = new Map(); // label -> [[x, y]] of the shown source
  let pending = false;
  let health = [];
  $("mode").textContent = "live";
  const redraw = () => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      const frame = latest.get(view.source) || null;
      const locals = [...latest.values()].filter((f) => f.source.startsWith("sensor/"));
      drawFrame(frame, tails, locals);
      drawNodes(health);
      // Drawn: the DOM holds the frame, painted right after this callback.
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
  $("source").onchange = (e) => {
    view.source = e.target.value;
    tails.clear();
    redraw();
  };
  $("show-sensors").onchange = redraw;
  const events = new EventSource("events");
  // `latest`: a frame sent before this page connected, drawn but not timed.
  const onFrame = (e) => {
    const f = JSON.parse(e.data);
    if (e.type === "latest") f.measured = true;
    const before = latest.get(f.source);
    latest.set(f.source, f);
    if (f.source === view.source) {
      // A scan not after the last: the network was started again, and its
      // labels are new ones even where they read the same.
      if (before && f.scan <= before.scan) tails.clear();
      const seen = new Set();
      for (const t of f.tracks) {
        if (t.label == null) continue;
        seen.add(t.label);
        const path = tails.get(t.label) || [];
        path.push([t.x[0], t.x[1]]);
        if (path.length > TAIL) path.shift();
        tails.set(t.label, path);
      }
      for (const label of [...tails.keys()]) if (!seen.has(label)) tails.delete(label);
    }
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
  const index = new Map(); // source -> Map(scan -> frame)
  for (const f of run.frames) {
    if (!index.has(f.source)) index.set(f.source, new Map());
    index.get(f.source).set(f.scan, f);
  }
  $("mode").textContent = `replay · scans ${run.scans[0]}–${run.scans[1]}`;
  $("replay-controls").hidden = false;
  for (const e of document.querySelectorAll(".live-only")) e.hidden = true;
  const slider = $("scan");
  slider.min = run.scans[0];
  slider.max = run.scans[1];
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
  slider.value = params.has("scan") ? params.get("scan") : run.scans[0];
  // The address follows what is shown, so that it can be sent to someone.
  const follow = () => {
    const p = new URLSearchParams(location.search);
    p.set("scan", slider.value);
    if (view.source) p.set("source", view.source);
    if ($("show-sensors").checked) p.set("sensors", "1");
    else p.delete("sensors");
    history.replaceState(null, "", `?${p}`);
  };
  // A finished run has no nodes to watch.
  $("nodes").hidden = $("nodes-title").hidden = true;
  const show = () => {
    const scan = Number(slider.value);
    const frames = index.get(view.source) || new Map();
    const tails = new Map();
    for (let k = scan - TAIL + 1; k <= scan; k++) {
      for (const t of frames.get(k)?.tracks ?? []) {
        if (t.label == null) continue;
        if (!tails.has(t.label)) tails.set(t.label, []);
        tails.get(t.label).push([t.x[0], t.x[1]]);
      }
    }
    const current = new Set((frames.get(scan)?.tracks ?? []).map((t) => t.label));
    for (const label of [...tails.keys()]) if (!current.has(label)) tails.delete(label);
    const locals = run.sensors.map((id) => index.get(`sensor/${id}`)?.get(scan)).filter(Boolean);
    drawFrame(frames.get(scan) || { source: view.source, scan, time: 0, tracks: [], contributors: [], gap: false }, tails, locals);
    follow();
  };
  slider.oninput = show;
  $("source").onchange = (e) => {
    view.source = e.target.value;
    show();
  };
  $("show-sensors").onchange = show;
  let timer = null;
  $("play").onclick = () => {
    if (timer) {
      clearInterval(timer);
      timer = null;
      $("play").textContent = "play";
      return;
    }
    $("play").textContent = "pause";
    if (Number(slider.value) >= run.scans[1]) slider.value = run.scans[0];
    timer = setInterval(() => {
      slider.value = Number(slider.value) + 1;
      show();
      if (Number(slider.value) >= run.scans[1]) $("play").onclick();
    }, 1000 / Number($("speed").value));
  };
  // A new speed takes effect at once while playing.
  $("speed").onchange = () => {
    if (timer) {
      $("play").onclick();
      $("play").onclick();
    }
  };
  show();
  view.ready = true;
}

async function main() {
  // `?sensors=1` opens with the sensors' local tracks shown.
  $("show-sensors").checked = new URLSearchParams(location.search).has("sensors");
  scene = await (await fetch("scene.json")).json();
  view.mode = scene.mode;
  drawScene();
  enableZoomAndPan();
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
