// One valve: b, w_b, RUL and f_m over usage time with their spread, the recent position trace
// against the command, the last day per minute (rollups where raw samples were pruned), a
// usage-range selection and a CSV export; appended to live.

import {
  age, el, finite, fixedHours, hours, NE107_LABEL, num, pct, rulHours, STALE_AFTER_S, STATUS_LABEL,
} from "./format.js";
import { api, liveStream, setLiveState, startPage } from "./session.js";

const valveId = decodeURIComponent(window.location.pathname.replace(/\/+$/, "").split("/").pop());
const TRACE_S = 120;
const MINUTES_S = 86400;
const CHART_HEIGHT = 220;
const HISTORY_PAGE = 10000;
const HISTORY_MAX = 200000;

let valve = null; // {valve_id, label, site, model_id, ...} from /prognoses
let snapshots = []; // {last_t, usage_time_s, samples, prognosis}, in time order
let range = "all";
const charts = {};
let syncing = false;

const plus = (m, s, k) => (finite(m) === null || finite(s) === null ? null : m + k * s);

function columns() {
  const cols = { x: [], b: [[], [], []], w: [[], [], []], rul: [[], [], []], fm: [[], [], []] };
  for (const snap of snapshots) {
    const p = snap.prognosis;
    cols.x.push(hours(snap.usage_time_s));
    const fr = p.friction ?? {}, wr = p.wear_rate ?? {}, rul = p.rul_s ?? {}, mf = p.moving_fraction ?? {};
    cols.b[0].push(finite(fr.mean)); cols.b[1].push(plus(fr.mean, fr.std, -2)); cols.b[2].push(plus(fr.mean, fr.std, 2));
    cols.w[0].push(finite(wr.mean)); cols.w[1].push(plus(wr.mean, wr.std, -2)); cols.w[2].push(plus(wr.mean, wr.std, 2));
    cols.rul[0].push(hours(finite(rul.p50))); cols.rul[1].push(hours(finite(rul.p05))); cols.rul[2].push(hours(finite(rul.p95)));
    cols.fm[0].push(finite(mf.mean)); cols.fm[1].push(finite(mf.p05)); cols.fm[2].push(finite(mf.p95));
  }
  return cols;
}

function syncX(u, key) {
  if (key !== "x" || syncing) return;
  syncing = true;
  for (const other of Object.values(charts)) {
    if (other !== u && other.usage) other.setScale("x", { min: u.scales.x.min, max: u.scales.x.max });
  }
  syncing = false;
}

/** The RUL chart's y range: from 0 to twice the largest p50 shown, so a p95 far out (or a
 * prediction from before the wear rate was learned) does not flatten the rest. */
function rulRange(u, lo, hi) {
  const p50 = u.data[1].filter((v) => v !== null && v !== undefined);
  const top = p50.length ? 2 * Math.max(...p50) : hi;
  return [0, Math.max(Math.min(hi, top), 1e-3)];
}

function bandChart(id, { label, color, fill, yLabel, digits = 3, lowLabel = "−2σ", highLabel = "+2σ", yRange }) {
  const box = document.getElementById(id);
  const edge = { stroke: color, width: 1, dash: [4, 3], points: { show: false } };
  const u = new uPlot({
    width: box.clientWidth || 500, height: CHART_HEIGHT,
    scales: { x: { time: false }, ...(yRange ? { y: { range: yRange } } : {}) },
    cursor: { sync: { key: "usage" } },
    axes: [{ label: "usage time, h" }, { label: yLabel, size: 70, values: (_, ticks) => ticks.map((t) => num(t, digits)) }],
    series: [
      { label: "usage h", value: (_, v) => num(v, 3) },
      { label, stroke: color, width: 2, points: { show: false }, value: (_, v) => num(v, digits) },
      { label: lowLabel, ...edge, value: (_, v) => num(v, digits) },
      { label: highLabel, ...edge, value: (_, v) => num(v, digits) },
    ],
    bands: [{ series: [3, 2], fill }],
    hooks: { setScale: [syncX] },
  }, [[], [], [], []], box);
  u.usage = true;
  charts[id] = u;
  return u;
}

function traceChart() {
  const box = document.getElementById("chart-trace");
  charts["chart-trace"] = new uPlot({
    width: box.clientWidth || 900, height: CHART_HEIGHT,
    scales: { x: { time: false }, y: { range: (u, lo, hi) => [Math.min(-5, lo), Math.max(95, hi)] } },
    axes: [{ label: "seconds before the last sample" }, { label: "°", size: 50 }],
    series: [
      { label: "t, s", value: (_, v) => num(v, 2) },
      { label: "command (set-point)", stroke: "#8a8f98", width: 2, dash: [6, 4], points: { show: false },
        value: (_, v) => num(v, 1) },
      { label: "position", stroke: "#2f6fad", width: 1.5, points: { show: false }, value: (_, v) => num(v, 1) },
    ],
  }, [[], [], []], box);
}

function minutesChart() {
  const box = document.getElementById("chart-minutes");
  const edge = { stroke: "#2f6fad", width: 1, dash: [4, 3], points: { show: false }, value: (_, v) => num(v, 1) };
  charts["chart-minutes"] = new uPlot({
    width: box.clientWidth || 900, height: CHART_HEIGHT,
    scales: { x: { time: false }, y: { range: (u, lo, hi) => [Math.min(-5, lo), Math.max(95, hi)] },
              s: { range: [0, 60] } },
    axes: [{ label: "hours before the last sample" }, { label: "°", size: 50 },
           { scale: "s", side: 1, label: "moving s per minute", grid: { show: false } }],
    series: [
      { label: "h", value: (_, v) => num(v, 3) },
      { label: "mean position", stroke: "#2f6fad", width: 2, points: { show: false }, value: (_, v) => num(v, 1) },
      { label: "min", ...edge },
      { label: "max", ...edge },
      { label: "moving", scale: "s", stroke: "#2f8f5b", width: 1, points: { show: false }, value: (_, v) => num(v, 1) },
    ],
    bands: [{ series: [3, 2], fill: "rgba(47, 111, 173, 0.15)" }],
  }, [[], [], [], [], []], box);
}

function applyRange() {
  const lastH = snapshots.length ? hours(snapshots[snapshots.length - 1].usage_time_s) : null;
  for (const u of Object.values(charts)) {
    if (!u.usage || lastH === null) continue;
    if (range === "all") {
      const xs = u.data[0];
      if (xs.length) u.setScale("x", { min: xs[0], max: xs[xs.length - 1] > xs[0] ? xs[xs.length - 1] : xs[0] + 1e-3 });
    } else {
      u.setScale("x", { min: Math.max(0, lastH - hours(Number(range))), max: lastH });
    }
  }
}

function drawHistory() {
  const c = columns();
  syncing = true; // setData re-ranges each chart; the range below is applied to all at once
  charts["chart-friction"].setData([c.x, ...c.b]);
  charts["chart-wear"].setData([c.x, ...c.w]);
  charts["chart-rul"].setData([c.x, ...c.rul]);
  charts["chart-fm"].setData([c.x, ...c.fm]);
  syncing = false;
  applyRange();
}

const CALIBRATION_HELP = "×: what this valve's own record scaled its p05–p95 by (below 1: narrower than modelled, "
  + "from how far its earlier forecasts were revised). friction growth: how much the friction measured on "
  + "full-voltage strokes grew over the latest half of its record against what its prognoses predicted; "
  + "where that departs from 0 beyond its noise, the interval is widened to hold it.";

// "×0.62 · friction growth −4%": the interval factor and, once there is a growth check, how far the
// measured growth of the friction departed from the predicted one
function calibration(p) {
  if (!p || !Number.isFinite(p.interval_factor)) return "–";
  const factor = `×${p.interval_factor.toFixed(2)}`;
  const ratio = p.friction_growth_ratio;
  if (!Number.isFinite(ratio)) return factor;
  const change = Math.round((ratio - 1) * 100);
  return `${factor} · friction growth ${change > 0 ? "+" : change < 0 ? "−" : "±"}${Math.abs(change)}%`;
}

function summary() {
  const p = snapshots.length ? snapshots[snapshots.length - 1].prognosis : valve?.prognosis;
  const status = p?.status ?? "no_data";
  const ne107 = valve?.ne107?.category ?? "check_function";
  document.getElementById("valve-title").textContent = valveId;
  document.title = `valve-health · ${valveId}`;
  const lastT = p?.last_t ?? valve?.last_t;
  const seconds = lastT ? Date.now() / 1000 - lastT : null;
  const fact = (name, value, extra = {}) => el("div", { class: "fact", ...extra }, el("span", {}, name), el("strong", {}, value));
  document.getElementById("summary").replaceChildren(
    el("div", { class: "fact" }, el("span", {}, valve?.label ?? ""),
       el("strong", {}, el("span", { class: `badge ${status}`, dataset: { col: "status" } }, STATUS_LABEL[status] ?? status))),
    fact("NE 107", el("span", { class: `ne107 ${ne107}`, dataset: { col: "ne107" } }, NE107_LABEL[ne107] ?? ne107),
         { title: (valve?.ne107?.reasons ?? []).map((r) => r.message).join("\n") || null }),
    fact("site", valve?.site ?? "–"),
    fact("life", String(valve?.life ?? p?.life ?? 1), { dataset: { col: "life" } }),
    fact("RUL p50 (usage h)", rulHours(p, "p50"), { title: p?.rul_unbounded_reason ?? null }),
    fact("p05–p95 (h)", `${rulHours(p, "p05")} – ${rulHours(p, "p95")}`, { title: p?.rul_unbounded_reason ?? null }),
    fact("interval calibration", calibration(p), { dataset: { col: "calibration" }, title: CALIBRATION_HELP }),
    fact("usage (h)", fixedHours(p?.usage_time_s)),
    fact("moving", pct(p?.moving_fraction?.mean)),
    fact("90° stroke / limit", p && Number.isFinite(p.stroke_time_s)
      ? `${num(p.stroke_time_s)} / ${num(p.max_stroke_time_s)} s` : "–"),
    fact("last telemetry", age(seconds), { class: `fact${seconds === null || seconds > STALE_AFTER_S ? " stale" : ""}` }),
  );
}

async function loadHistory() {
  const items = [];
  let since = null;
  do {
    const page = await api(`/valves/${encodeURIComponent(valveId)}/history`,
                           { since, limit: HISTORY_PAGE, life: valve?.life ?? 1 });
    items.push(...page.items);
    since = page.next_since;
  } while (since !== null && items.length < HISTORY_MAX);
  snapshots = items;
}

async function loadTrace() {
  const s = await api(`/valves/${encodeURIComponent(valveId)}/samples`, { seconds: TRACE_S });
  const end = s.t.length ? s.t[s.t.length - 1] : 0;
  charts["chart-trace"].setData([s.t.map((t) => t - end), s.command_deg, s.position_deg]);
}

async function loadMinutes() {
  const m = await api(`/valves/${encodeURIComponent(valveId)}/minutes`, { seconds: MINUTES_S });
  const end = valve?.last_t ?? (m.minute_t.length ? m.minute_t[m.minute_t.length - 1] : 0);
  charts["chart-minutes"].setData([m.minute_t.map((t) => (t - end) / 3600), m.position_mean_deg,
                                   m.position_min_deg, m.position_max_deg, m.moving_s]);
}

async function loadValve() {
  // the fleet listing carries label, site and model: page through it until the valve turns up
  for (let offset = 0; ; offset += 1000) {
    const page = await api("/prognoses", { limit: 1000, offset });
    valve = page.items.find((v) => v.valve_id === valveId) ?? null;
    if (valve || offset + page.items.length >= page.total || !page.items.length) break;
  }
  if (!valve) throw new Error(`valve ${valveId} is not registered`);
}

async function loadEvents() {
  const page = await api(`/valves/${encodeURIComponent(valveId)}/events`);
  if (valve) valve.life = page.life;
  const when = (t) => new Date(t * 1000).toISOString().replace("T", " ").slice(0, 19) + " UTC";
  document.querySelector("#events tbody").replaceChildren(...page.items.map((e) => el("tr", { dataset: { kind: e.kind } },
    el("td", {}, when(e.t)), el("td", {}, e.starts_life ? `${e.kind} (life ${e.starts_life} starts)` : e.kind),
    el("td", { class: "num" }, String(e.life)), el("td", { class: "num" }, fixedHours(e.usage_time_s)),
    el("td", {}, e.note ?? ""))));
}

async function reload() {
  await loadEvents();
  await Promise.all([loadHistory(), loadTrace(), loadMinutes()]);
  drawHistory();
  summary();
}

let drawTimer = null;
let traceTimer = null;
let minutesTimer = null;
function onPrognosis(message) {
  const p = message.prognosis;
  if (valve && p.life !== undefined && p.life !== valve.life) { // replaced or repaired: a new life
    valve.life = p.life;
    if (p.ne107) valve.ne107 = p.ne107;
    snapshots = [];
    reload().catch(showError);
    return;
  }
  const last = snapshots[snapshots.length - 1];
  if (last && !(p.last_t > last.last_t)) return;
  snapshots.push({ last_t: p.last_t, usage_time_s: p.usage_time_s, samples: p.samples, prognosis: p });
  drawTimer ??= setTimeout(() => { drawTimer = null; drawHistory(); summary(); }, 300);
  traceTimer ??= setTimeout(() => { traceTimer = null; loadTrace().catch(showError); }, 1500);
  if (valve) valve.last_t = p.last_t;
  if (valve && p.ne107) valve.ne107 = p.ne107;
  minutesTimer ??= setTimeout(() => { minutesTimer = null; loadMinutes().catch(showError); }, 60000);
}

function csv() {
  const x = charts["chart-rul"].scales.x;
  // the snapshots in the usage range the charts show (selection or zoom)
  const shown = (h) => !Number.isFinite(x.min) || (h >= x.min - 1e-9 && h <= x.max + 1e-9);
  const rows = snapshots.filter((s) => shown(hours(s.usage_time_s)));
  const header = ["last_t", "usage_time_s", "samples", "status", "friction_mean", "friction_std",
                  "wear_rate_mean", "wear_rate_std", "rul_mean_s", "rul_p05_s", "rul_p50_s", "rul_p95_s",
                  "moving_fraction_mean", "moving_fraction_p05", "moving_fraction_p95",
                  "steady_speed_mean", "stroke_time_s", "interval_factor", "friction_growth_ratio"];
  const cell = (v) => (v === null || v === undefined ? "" : String(v));
  const lines = rows.map(({ last_t, usage_time_s, samples, prognosis: p }) => [
    last_t, usage_time_s, samples, p.status, p.friction?.mean, p.friction?.std, p.wear_rate?.mean,
    p.wear_rate?.std, p.rul_s?.mean, p.rul_s?.p05, p.rul_s?.p50, p.rul_s?.p95, p.moving_fraction?.mean,
    p.moving_fraction?.p05, p.moving_fraction?.p95, p.steady_speed?.mean, p.stroke_time_s, p.interval_factor,
    p.friction_growth_ratio,
  ].map(cell).join(","));
  return [header.join(","), ...lines].join("\n") + "\n";
}

function exportCsv() {
  const blob = new Blob([csv()], { type: "text/csv" });
  const link = el("a", { href: URL.createObjectURL(blob), download: `${valveId}-history.csv` });
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(link.href), 10000);
}

function showError(error) {
  const box = document.getElementById("valve-error");
  box.hidden = false;
  box.textContent = `Could not load valve ${valveId}: ${error.message}`;
}

async function main() {
  await startPage();
  document.getElementById("valve").hidden = false;
  bandChart("chart-friction", { label: "b", color: "#b5462f", fill: "rgba(181, 70, 47, 0.15)", yLabel: "b" });
  bandChart("chart-wear", { label: "w_b", color: "#7a4fb0", fill: "rgba(122, 79, 176, 0.15)", yLabel: "w_b" });
  bandChart("chart-rul", { label: "RUL p50", color: "#d97a00", fill: "rgba(217, 122, 0, 0.18)", yLabel: "h", digits: 2,
                           lowLabel: "p05", highLabel: "p95", yRange: rulRange });
  bandChart("chart-fm", { label: "f_m", color: "#2f8f5b", fill: "rgba(47, 143, 91, 0.18)", yLabel: "f_m", digits: 2,
                          lowLabel: "p05", highLabel: "p95" });
  traceChart();
  minutesChart();
  window.addEventListener("resize", () => {
    for (const [id, u] of Object.entries(charts)) {
      u.setSize({ width: document.getElementById(id).clientWidth, height: CHART_HEIGHT });
    }
  });
  document.getElementById("range").addEventListener("change", (event) => { range = event.target.value; applyRange(); });
  document.getElementById("export-csv").addEventListener("click", exportCsv);
  await loadValve();
  await reload();
  liveStream({ valveId, onMessage: onPrognosis, onState: setLiveState,
               onOpen: () => reload().catch(showError) });
  setInterval(summary, 5000);
}

main().catch(showError);
