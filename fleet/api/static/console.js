// agvfleet console: talks to the API of the server that serves it (same origin), with the
// bearer token kept in this browser's localStorage. No build step, no outside assets.
// Everything the server sends is put in the page as text, never as HTML.
"use strict";

const API = "/api/v1";
const TOKEN_KEY = "agvfleet-token";
const TRAIL = 40;            // positions kept per AGV for its drawn path
const SVG = "http://www.w3.org/2000/svg";

const state = {
  token: localStorage.getItem(TOKEN_KEY) || "",
  role: "", site: null, agvs: new Map(), jobs: new Map(), trails: new Map(), t: 0,
  paths: new Map(), stream: null,
};

const $ = (sel) => document.querySelector(sel);
function el(tag, attrs = {}, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}
function svg(tag, attrs = {}, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

async function call(method, path, body, headers = {}) {
  const init = { method, headers: { Authorization: `Bearer ${state.token}`, ...headers } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await fetch(API + path, init);
  const type = response.headers.get("content-type") || "";
  const data = type.includes("json") ? await response.json() : await response.blob();
  if (!response.ok) {
    const problem = data && data.detail ? data : { detail: response.statusText, code: "" };
    const error = new Error(problem.detail);
    error.problem = problem;
    error.status = response.status;
    throw error;
  }
  return data;
}

// ------------------------------------------------------------------------ the map
function mapY(y) { return state.site.origin[1] + state.site.size_m[1] - y; }
function mapX(x) { return x - state.site.origin[0]; }

async function drawSite() {
  const site = state.site;
  const map = $("#map");
  map.replaceChildren();
  const [w, h] = site.size_m;
  map.setAttribute("viewBox", `0 0 ${w} ${h}`);
  try {
    const blob = await call("GET", "/site/map.png");
    map.appendChild(svg("image", { href: URL.createObjectURL(blob), x: 0, y: 0, width: w,
      height: h, preserveAspectRatio: "none", style: "image-rendering: pixelated" }));
  } catch (err) { /* the map image is a nicety: stations and AGVs still show */ }
  const zones = svg("g", { id: "zones" });
  for (const zone of site.zones) {
    const points = zone.polygon.map(([x, y]) => `${mapX(x)},${mapY(y)}`).join(" ");
    const poly = svg("polygon", { class: "zone", points });
    poly.appendChild(svg("title", {}, `${zone.name} (${zone.kind})`));
    zones.appendChild(poly);
  }
  map.appendChild(zones);
  const stations = svg("g", { id: "stations" });
  for (const s of site.stations) {
    const g = svg("g", { class: `station ${s.kind}`, "data-station": s.name,
      transform: `translate(${mapX(s.x)},${mapY(s.y)})` });
    g.appendChild(svg("rect", { x: -0.4, y: -0.4, width: 0.8, height: 0.8 }));
    if (s.kind !== "parking") g.appendChild(svg("text", { x: 0.6, y: -0.5 }, s.name));
    g.appendChild(svg("title", {}, `${s.name} (${s.kind})`));
    stations.appendChild(g);
  }
  map.appendChild(stations);
  map.appendChild(svg("g", { id: "trails" }));
  map.appendChild(svg("g", { id: "paths" }));
  map.appendChild(svg("g", { id: "agv-layer" }));
}

function modeClass(agv) {
  if (agv.connection !== "online") return agv.connection;
  if (agv.out_of_service) return "out-of-service";
  if (agv.paused) return "paused";
  return agv.mode;
}

function drawAgv(agv) {
  if (!state.site || agv.x === null) return;
  const layer = $("#agv-layer");
  let g = layer.querySelector(`[data-serial="${CSS.escape(agv.serial)}"]`);
  if (!g) {
    g = svg("g", { "data-serial": agv.serial });
    g.appendChild(svg("circle", { r: 0.7 }));
    g.appendChild(svg("line", { x1: 0, y1: 0, x2: 0.7, y2: 0 }));
    g.appendChild(svg("text", { x: 0.9, y: 0.5 }));
    g.appendChild(svg("title"));
    layer.appendChild(g);
  }
  g.setAttribute("class", `agv-marker ${modeClass(agv)}`);
  const deg = -(agv.theta || 0) * 180 / Math.PI;
  g.setAttribute("transform", `translate(${mapX(agv.x)},${mapY(agv.y)}) rotate(${deg})`);
  g.dataset.x = agv.x.toFixed(2);
  g.dataset.y = agv.y.toFixed(2);
  g.querySelector("text").textContent = `${agv.serial} ${Math.round(agv.battery_percent)}%`;
  g.querySelector("text").setAttribute("transform", `rotate(${-deg})`);
  g.querySelector("title").textContent =
    `${agv.serial}: ${modeClass(agv)}, ${agv.battery_percent.toFixed(0)} %` +
    (agv.job_id ? `, ${agv.job_id}` : "");
  const trail = state.trails.get(agv.serial) || [];
  const last = trail[trail.length - 1];
  if (!last || Math.hypot(last[0] - agv.x, last[1] - agv.y) > 0.2) {
    trail.push([agv.x, agv.y]);
    if (trail.length > TRAIL) trail.shift();
  }
  state.trails.set(agv.serial, trail);
  let path = $("#trails").querySelector(`[data-serial="${CSS.escape(agv.serial)}"]`);
  if (!path) {
    path = svg("polyline", { class: "trail", "data-serial": agv.serial });
    $("#trails").appendChild(path);
  }
  path.setAttribute("points", trail.map(([x, y]) => `${mapX(x)},${mapY(y)}`).join(" "));
  drawPath(agv.serial);
}

// The order path ahead of an AGV: its base (released, solid) and horizon (dashed), from
// the order the dispatcher sent, drawn from where the AGV stands on, while that order runs.
function ahead(points, x, y) {
  // the points after the segment nearest (x, y): those not passed yet
  let best = 0, bestD = Infinity;
  for (let i = 0; i + 1 < points.length; i++) {
    const [ax, ay] = points[i], [bx, by] = points[i + 1];
    const dx = bx - ax, dy = by - ay, len = dx * dx + dy * dy;
    const u = len > 0 ? Math.max(0, Math.min(1, ((x - ax) * dx + (y - ay) * dy) / len)) : 0;
    const d = Math.hypot(ax + u * dx - x, ay + u * dy - y);
    if (d < bestD) { bestD = d; best = i + 1; }
  }
  return points.slice(best);
}

function drawPath(serial) {
  if (!state.site) return;
  const layer = $("#paths");
  const agv = state.agvs.get(serial);
  const path = state.paths.get(serial);
  const running = agv && path && agv.x !== null && agv.order_id === path.order_id &&
    agv.mode !== "idle" && agv.connection === "online";
  for (const part of ["base", "horizon"]) {
    let line = layer.querySelector(`[data-serial="${CSS.escape(serial)}"][data-part="${part}"]`);
    if (!running) { if (line) line.remove(); continue; }
    if (!line) {
      line = svg("polyline", { class: `path-${part}`, "data-serial": serial, "data-part": part });
      layer.appendChild(line);
    }
    const points = part === "base" ? [[agv.x, agv.y], ...ahead(path.base, agv.x, agv.y)]
      : path.horizon;
    line.dataset.order = path.order_id;
    line.dataset.points = String(points.length);
    line.setAttribute("points", points.map(([x, y]) => `${mapX(x)},${mapY(y)}`).join(" "));
  }
}

function takePath(path) {
  state.paths.set(path.serial, path);
  drawPath(path.serial);
}

// ------------------------------------------------------------------------- AGVs
// what the operators asked (pause_asked, given while the AGV reports otherwise) decides
// the buttons; what the AGV reports (paused) its colour
const asked = (a) => (a.pause_asked === null || a.pause_asked === undefined ? a.paused
  : a.pause_asked);
const COMMANDS = [
  ["pause", "Pause", (a) => !asked(a)], ["resume", "Resume", (a) => asked(a)],
  ["out-of-service", "Out", (a) => !a.out_of_service],
  ["in-service", "In service", (a) => a.out_of_service],
  ["charge", "Charge", (a) => a.mode === "idle" && !asked(a)],
];

function renderAgvRow(agv) {
  const body = $("#agv-table tbody");
  let row = body.querySelector(`tr[data-serial="${CSS.escape(agv.serial)}"]`);
  if (!row) {
    row = el("tr", { "data-serial": agv.serial });
    for (const name of ["serial", "mode", "battery", "job", "actions"]) {
      row.appendChild(el("td", { class: name }));
    }
    const rows = [...body.children];
    const after = rows.find((r) => r.dataset.serial > agv.serial);
    body.insertBefore(row, after || null);
  }
  row.querySelector(".serial").textContent = agv.serial;
  const flags = [agv.connection !== "online" && agv.connection !== agv.mode ? agv.connection : "",
    agv.paused ? "paused" : "", asked(agv) !== agv.paused ? (asked(agv) ? "pause asked"
      : "resume asked") : "", agv.out_of_service ? "out of service" : "",
    agv.stuck ? "stuck" : "", ...agv.errors].filter(Boolean);
  row.querySelector(".mode").textContent = agv.mode + (flags.length ? ` (${flags.join(", ")})` : "");
  row.dataset.mode = agv.mode;
  row.dataset.paused = String(agv.paused);
  row.dataset.outOfService = String(agv.out_of_service);
  const battery = row.querySelector(".battery");
  battery.replaceChildren();
  const bar = el("span", { class: "battery" + (agv.battery_percent < 25 ? " low" : "") });
  const fill = el("i");
  fill.style.width = `${Math.max(0, Math.min(100, agv.battery_percent))}%`;
  bar.appendChild(fill);
  battery.appendChild(bar);
  battery.appendChild(document.createTextNode(`${agv.battery_percent.toFixed(0)} %`));
  row.querySelector(".job").textContent = agv.job_id || agv.pending_job_id || "";
  const actions = row.querySelector(".actions");
  const operator = state.role === "operator" || state.role === "admin";
  const wanted = COMMANDS.filter(([, , shown]) => shown(agv)).map(([cmd]) => cmd);
  const key = `${wanted.join(",")}|${operator}|${agv.connection}`;
  if (actions.dataset.key === key) return;     // the same buttons: keep them (and clicks)
  actions.dataset.key = key;
  actions.replaceChildren();
  for (const [cmd, label] of COMMANDS.filter(([c]) => wanted.includes(c))) {
    const button = el("button", { type: "button", class: "small", "data-cmd": cmd,
      "data-serial": agv.serial, title: `${cmd.replaceAll("-", " ")} ${agv.serial}` }, label);
    button.disabled = !operator || agv.connection !== "online" && cmd !== "in-service" &&
      cmd !== "out-of-service";
    actions.appendChild(button);
  }
}

async function command(serial, cmd) {
  try {
    const reply = await call("POST", `/agvs/${encodeURIComponent(serial)}/${cmd}`, {});
    takeAgvs([reply.agv]);
  } catch (err) {
    alertLine({ level: "error", text: `${serial} ${cmd}: ${err.message}` });
  }
}

function takeAgvs(agvs) {
  for (const agv of agvs) {
    state.agvs.set(agv.serial, agv);
    renderAgvRow(agv);
    drawAgv(agv);
  }
}

// ------------------------------------------------------------------------- jobs
function isLate(job) {
  if (!job.deadline) return false;
  if (job.late) return true;
  const open = !["DONE", "FAILED", "CANCELLED"].includes(job.state);
  const now = Date.parse("2024-01-01T00:00:00Z") + state.t * 1000;
  return open && now > Date.parse(job.deadline);
}

function shortTime(iso) { return iso ? iso.slice(11, 19) : ""; }

function renderJob(job) {
  const body = $("#job-table tbody");
  let row = body.querySelector(`tr[data-job="${CSS.escape(job.id)}"]`);
  if (!row) {
    row = el("tr", { "data-job": job.id });
    for (const name of ["id", "state", "route", "agv", "prio", "due", "actions"]) {
      row.appendChild(el("td", { class: name }));
    }
    body.insertBefore(row, body.firstChild);
  }
  row.querySelector(".id").textContent = job.id;
  row.querySelector(".state").textContent = job.state;
  row.querySelector(".route").textContent = `${job.pickup} → ${job.dropoff}`;
  row.querySelector(".agv").textContent = job.assigned_agv || "";
  row.querySelector(".prio").textContent = String(job.priority);
  row.querySelector(".due").textContent = shortTime(job.deadline);
  row.dataset.state = job.state;
  row.classList.toggle("late", isLate(job));
  const actions = row.querySelector(".actions");
  const operator = state.role === "operator" || state.role === "admin";
  const cancellable = operator && ["QUEUED", "ASSIGNED", "TO_PICKUP"].includes(job.state);
  const recoverable = operator && job.state === "RECOVERY";
  const key = `${cancellable}|${recoverable}`;
  if (actions.dataset.key === key) { applyFilter(row, job); return; }
  actions.dataset.key = key;
  actions.replaceChildren();
  if (cancellable) {
    actions.appendChild(el("button", { type: "button", class: "small", "data-cancel": job.id },
      "Cancel"));
  }
  if (recoverable) {
    // the operator's decision: what was found of the load
    for (const [outcome, label] of RECOVER_OUTCOMES) {
      actions.appendChild(el("button", { type: "button", class: "small",
        "data-recover": job.id, "data-outcome": outcome,
        title: `${job.id}: the load was ${outcome}` }, label));
    }
  }
  applyFilter(row, job);
}

const RECOVER_OUTCOMES = [["delivered", "Delivered"], ["returned", "Returned"],
  ["lost", "Lost"]];

async function recover(jobId, outcome) {
  const note = window.prompt(`${jobId} ${outcome}: a note (optional)`, "") || "";
  try {
    takeJob(await call("POST", `/jobs/${encodeURIComponent(jobId)}/recover`,
      note ? { outcome, note } : { outcome }));
  } catch (err) {
    alertLine({ level: "error", text: `recover ${jobId}: ${err.message}` });
  }
}

function applyFilter(row, job) {
  const wanted = $("#filter-state").value;
  const station = $("#filter-station").value;
  const lateOnly = $("#filter-late").checked;
  const open = !["DONE", "FAILED", "CANCELLED"].includes(job.state);
  const show = (!wanted || (wanted === "open" ? open : job.state === wanted)) &&
    (!station || job.pickup === station || job.dropoff === station) &&
    (!lateOnly || isLate(job));
  row.hidden = !show;
}

function refilter() {
  for (const job of state.jobs.values()) {
    const row = $(`#job-table tr[data-job="${CSS.escape(job.id)}"]`);
    if (row) applyFilter(row, job);
  }
}

function takeJob(job) {
  state.jobs.set(job.id, job);
  renderJob(job);
}

async function loadJobs() {
  const since = new Date(Date.parse("2024-01-01T00:00:00Z") + (state.t - 8 * 3600) * 1000);
  const page = await call("GET", `/jobs?limit=1000&since=${encodeURIComponent(since.toISOString())}`);
  for (const job of page.jobs) takeJob(job);
}

// ----------------------------------------------------------------------- alerts
function alertLine(alert) {
  const list = $("#alerts");
  const at = alert.t !== undefined ? shortTime(new Date(Date.parse("2024-01-01T00:00:00Z") +
    alert.t * 1000).toISOString()) + " " : "";
  list.insertBefore(el("li", { class: alert.level || "warn" }, at + alert.text), list.firstChild);
  while (list.children.length > 50) list.removeChild(list.lastChild);
}

// ------------------------------------------------------------------------- KPIs
const KPI_LABELS = [
  ["jobs_done", "jobs done"], ["jobs_open", "jobs open"], ["jobs_late", "late"],
  ["on_time_percent", "on time %"], ["mean_lead_time_s", "lead time s"],
  ["agvs_online", "AGVs online"], ["agvs_working", "working"], ["agvs_driving", "driving"],
  ["agvs_paused", "paused"], ["agvs_out_of_service", "out of service"],
  ["mean_battery_percent", "battery %"],
];

async function loadKpis() {
  try {
    const k = await call("GET", "/kpis");
    const box = $("#kpis");
    box.replaceChildren();
    for (const [key, label] of KPI_LABELS) {
      const cell = el("div", { class: "kpi", id: `kpi-${key}` });
      cell.appendChild(el("b", {}, k[key] === null ? "–" : String(k[key])));
      cell.appendChild(el("span", {}, label));
      box.appendChild(cell);
    }
  } catch (err) { /* shown by the stream's status */ }
}

// ------------------------------------------------------------------ event stream
async function stream() {
  const status = $("#status");
  while (state.token) {
    try {
      const controller = new AbortController();
      state.stream = controller;
      const response = await fetch(`${API}/events`, {
        headers: { Authorization: `Bearer ${state.token}` }, signal: controller.signal });
      if (!response.ok) throw new Error(`events: ${response.status}`);
      status.textContent = "live";
      status.className = "status on";
      const reader = response.body.getReader();
      const decoder = new TextDecoder();
      let buffer = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += decoder.decode(value, { stream: true });
        let end;
        while ((end = buffer.indexOf("\n\n")) >= 0) {
          handle(buffer.slice(0, end));
          buffer = buffer.slice(end + 2);
        }
      }
    } catch (err) { /* reconnect below */ }
    status.textContent = "offline";
    status.className = "status off";
    await new Promise((resolve) => setTimeout(resolve, 2000));
  }
}

function handle(block) {
  let kind = "message";
  const data = [];
  for (const line of block.split("\n")) {
    if (line.startsWith("event: ")) kind = line.slice(7);
    else if (line.startsWith("data: ")) data.push(line.slice(6));
  }
  if (!data.length) return;
  const payload = JSON.parse(data.join("\n"));
  if (kind === "agvs") {
    state.t = payload.t;
    $("#clock").textContent = shortTime(new Date(Date.parse("2024-01-01T00:00:00Z") +
      payload.t * 1000).toISOString());
    takeAgvs(payload.agvs);
  } else if (kind === "job") {
    takeJob(payload);
  } else if (kind === "path") {
    takePath(payload);
  } else if (kind === "alert") {
    alertLine(payload);
  } else if (kind === "dropped") {
    alertLine({ level: "warn", text: `${payload.events} events missed: reloading jobs` });
    loadJobs();
  }
}

// -------------------------------------------------------------------------- start
async function start() {
  if (!state.token) {
    $("#whoami").textContent = "sign in with your API token";
    return;
  }
  try {
    const me = await call("GET", "/whoami");
    state.role = me.role;
    $("#whoami").textContent = `${me.name} (${me.role})`;
  } catch (err) {
    $("#whoami").textContent = err.status === 401 ? "unknown token" : err.message;
    return;
  }
  state.site = await call("GET", "/site");
  $("#site-name").textContent = state.site.name;
  document.title = `${state.site.name} – agvfleet console`;
  await drawSite();
  const names = state.site.stations.filter((s) => !["parking", "charger"].includes(s.kind))
    .map((s) => s.name);
  for (const id of ["#pickup", "#dropoff", "#filter-station"]) {
    const select = $(id);
    for (const name of names) select.appendChild(el("option", { value: name }, name));
  }
  if (names.length > 1) $("#dropoff").value = names[1];
  $("#submit-btn").disabled = !(state.role === "operator" || state.role === "admin");
  try {
    takeAgvs(await call("GET", "/agvs"));
  } catch (err) { alertLine({ level: "error", text: err.message }); }
  stream();
  loadJobs().catch((err) => alertLine({ level: "error", text: err.message }));
  loadKpis();
  setInterval(loadKpis, 3000);
  setInterval(refilter, 5000);
}

$("#token-form").addEventListener("submit", (event) => {
  event.preventDefault();
  state.token = $("#token").value.trim();
  localStorage.setItem(TOKEN_KEY, state.token);
  if (state.stream) state.stream.abort();
  location.reload();
});

$("#submit-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  const out = $("#submit-result");
  const body = {
    pickup: $("#pickup").value, dropoff: $("#dropoff").value,
    priority: Number($("#priority").value || 0),
    load: { mass_kg: Number($("#mass").value || 0) },
  };
  const due = Number($("#due").value);
  if (due > 0) {
    body.deadline = new Date(Date.parse("2024-01-01T00:00:00Z") +
      (state.t + due * 60) * 1000).toISOString();
  }
  try {
    const key = (crypto.randomUUID ? crypto.randomUUID() : String(Math.random()).slice(2));
    const reply = await call("POST", "/jobs", body, { "Idempotency-Key": `console-${key}` });
    out.textContent = `${reply.id} submitted`;
    out.className = "ok";
    out.dataset.job = reply.id;
    takeJob(await call("GET", `/jobs/${encodeURIComponent(reply.id)}`));
  } catch (err) {
    const field = err.problem && err.problem.field ? ` [${err.problem.field}]` : "";
    out.textContent = `refused${field}: ${err.message}`;
    out.className = "err";
  }
});

$("#job-filters").addEventListener("change", refilter);
$("#alerts-clear").addEventListener("click", () => $("#alerts").replaceChildren());
document.addEventListener("click", async (event) => {
  const target = event.target;
  if (!(target instanceof HTMLButtonElement)) return;
  if (target.dataset.cmd) {
    target.disabled = true;
    await command(target.dataset.serial, target.dataset.cmd);
  } else if (target.dataset.recover) {
    target.disabled = true;
    await recover(target.dataset.recover, target.dataset.outcome);
  } else if (target.dataset.cancel) {
    target.disabled = true;
    try {
      takeJob(await call("POST", `/jobs/${encodeURIComponent(target.dataset.cancel)}/cancel`, {}));
    } catch (err) {
      alertLine({ level: "error", text: `cancel ${target.dataset.cancel}: ${err.message}` });
    }
  }
});

// A link may carry the token in its fragment (never sent to the server, so never in a
// log): a kiosk tablet's bookmark. It is stored and taken off the address bar.
if (location.hash.startsWith("#token=")) {
  state.token = decodeURIComponent(location.hash.slice(7));
  localStorage.setItem(TOKEN_KEY, state.token);
  history.replaceState(null, "", location.pathname);
}
$("#token").value = state.token;
start();
