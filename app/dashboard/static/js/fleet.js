// The fleet page: one row per valve, most urgent first, updated live from /api/v1/ws.

import { filterAlarmsBySite, loadAlarms, onAlarm, renderAlarms, setupAlarms } from "./alarms.js";
import {
  age, el, finite, fixedHours, hours, NE107_LABEL, NE107_RANK, niceStep, num, pct, rulHours, STALE_AFTER_S,
  STATUS_LABEL,
} from "./format.js";
import { api, liveStream, setLiveState, startPage } from "./session.js";

const STATUS_RANK = { end_of_life: 0, tracking: 1, learning: 2, no_data: 3 };
const valves = new Map(); // valve_id -> {valve_id, label, site, model_id, last_t, prognosis, ne107}
let sortKey = "urgency";
let sortDir = 1;
let siteFilter = "";
let histogram = null;
let renderPending = false;

const rulP50 = (item) => finite(item.prognosis?.rul_s?.p50);
const rulP05 = (item) => finite(item.prognosis?.rul_s?.p05);
const ageOf = (item) => (item.last_t ? Date.now() / 1000 - item.last_t : null);
const ne107Of = (item) => item.ne107?.category ?? "check_function";

// a missing value sorts last whichever the direction
function compareNullable(a, b, dir) {
  if (a === null && b === null) return 0;
  if (a === null) return 1;
  if (b === null) return -1;
  return (a < b ? -1 : a > b ? 1 : 0) * dir;
}

const SORTS = {
  valve_id: (item) => item.valve_id,
  site: (item) => item.site ?? null,
  ne107: (item) => NE107_RANK[ne107Of(item)],
  status: (item) => STATUS_RANK[item.prognosis?.status ?? "no_data"] ?? 3,
  rul_p50: rulP50,
  rul_p05: rulP05,
  moving: (item) => finite(item.prognosis?.moving_fraction?.mean),
  stroke: (item) => {
    const p = item.prognosis;
    return p && Number.isFinite(p.stroke_time_s) ? p.stroke_time_s / p.max_stroke_time_s : null;
  },
  age: ageOf,
};

function compare(a, b) {
  if (sortKey === "urgency") {
    // the most severe NE 107 category first, then the lowest pessimistic RUL (p05), valves
    // without a prognosis last
    const rank = compareNullable(SORTS.ne107(a), SORTS.ne107(b), 1);
    return (rank || compareNullable(rulP05(a), rulP05(b), sortDir) || compareNullable(rulP50(a), rulP50(b), sortDir)
            || a.valve_id.localeCompare(b.valve_id));
  }
  return compareNullable(SORTS[sortKey](a), SORTS[sortKey](b), sortDir) || a.valve_id.localeCompare(b.valve_id);
}

function strokeCell(p) {
  if (!p || !Number.isFinite(p.stroke_time_s)) return el("td", { class: "num", dataset: { col: "stroke" } }, "–");
  const ratio = p.stroke_time_s / p.max_stroke_time_s;
  const meter = el("span", { class: "meter" }, el("span", { style: `width:${Math.min(ratio, 1) * 100}%` }));
  return el("td", {
    class: `num${ratio >= 1 ? " over" : ratio > 0.85 ? " near" : ""}`, dataset: { col: "stroke" },
    title: `steady speed ${num(p.steady_speed?.mean, 3)} rad/s (limit ${num(Math.PI / 2 / p.max_stroke_time_s, 3)})`,
  }, `${num(p.stroke_time_s, 2)} / ${num(p.max_stroke_time_s, 2)} s `, meter);
}

function row(item) {
  const p = item.prognosis;
  const status = p?.status ?? "no_data";
  const seconds = ageOf(item);
  const stale = seconds === null || seconds > STALE_AFTER_S;
  const tr = el("tr", { dataset: { valveId: item.valve_id, status, ne107: ne107Of(item), lastT: item.last_t ?? "" },
                        class: stale ? "stale" : null });
  tr.append(
    el("td", { dataset: { col: "valve" } }, el("a", { href: `/valves/${encodeURIComponent(item.valve_id)}`,
                                                       title: item.label ?? "" }, item.valve_id),
       item.life > 1 ? el("small", { class: "life", dataset: { life: item.life } }, ` life ${item.life}`) : null),
    el("td", { dataset: { col: "site" } }, item.site ?? "–"),
    el("td", { dataset: { col: "ne107" }, title: (item.ne107?.reasons ?? []).map((r) => r.message).join("\n") },
       el("span", { class: `ne107 ${ne107Of(item)}` }, NE107_LABEL[ne107Of(item)])),
    el("td", { dataset: { col: "status" } }, el("span", { class: `badge ${status}` }, STATUS_LABEL[status] ?? status)),
    el("td", { class: "num strong", dataset: { col: "rul" }, title: p?.rul_unbounded_reason ?? null },
       rulHours(p, "p50")),
    el("td", { class: "num", dataset: { col: "band" }, title: p?.rul_unbounded_reason ?? null },
       p ? `${rulHours(p, "p05")} – ${rulHours(p, "p95")}` : "–"),
    el("td", { class: "num", dataset: { col: "moving" } }, pct(p?.moving_fraction?.mean)),
    strokeCell(p),
    el("td", { class: `num${stale ? " stale" : ""}`, dataset: { col: "age" } }, age(seconds)),
  );
  return tr;
}

function visible() {
  return [...valves.values()].filter((v) => !siteFilter || v.site === siteFilter).sort(compare);
}

function render() {
  renderPending = false;
  const items = visible();
  const body = document.querySelector("#fleet-table tbody");
  body.replaceChildren(...items.map(row));
  // the arrow marks the column sorted by; the default urgency order is no single column
  for (const th of document.querySelectorAll("#fleet-table th")) {
    th.classList.toggle("sorted", th.dataset.sort === sortKey);
    th.dataset.dir = th.dataset.sort === sortKey ? (sortDir > 0 ? "asc" : "desc") : "";
  }
  const order = document.getElementById("sort-order");
  order.textContent = sortKey === "urgency" ? "most urgent first: NE 107 category, then the lowest RUL p05"
    : `sorted by ${document.querySelector(`#fleet-table th[data-sort=${sortKey}]`).textContent}`;
  document.getElementById("sort-urgency").hidden = sortKey === "urgency";
  const failed = items.filter((v) => ne107Of(v) === "failure").length;
  document.getElementById("fleet-count").textContent =
    `${items.length} valve${items.length === 1 ? "" : "s"}${failed ? `, ${failed} in failure` : ""}`;
  updateHistogram(items);
}

function scheduleRender() {
  if (renderPending) return;
  renderPending = true;
  setTimeout(() => requestAnimationFrame(render), 200); // coalesce bursts of live updates
}

const HISTOGRAM_BINS = 8; // about; the bin width is a nice number of hours

/** Bins of the valves' RUL p50 (usage h) from 0 to a clipped upper end: a few valves far above
 * the rest (a nearly new valve, a wear rate still being learned) go into the last bin instead
 * of stretching the axis. Valves whose p50 is unbounded are counted apart. */
function histogramBins(items) {
  const values = items.map((v) => hours(rulP50(v))).filter((v) => v !== null).sort((a, b) => a - b);
  const unbounded = items.filter((v) => v.prognosis && rulP50(v) === null && v.prognosis.rul_unbounded_reason).length;
  const max = values.length ? values[values.length - 1] : 0;
  const p90 = values.length ? values[Math.floor(0.9 * (values.length - 1))] : 0;
  const top = Math.min(max, p90 > 0 ? 2 * p90 : max) || 1;
  const width = niceStep(top / HISTOGRAM_BINS);
  const bins = Math.max(1, Math.ceil(top / width - 1e-9));
  const counts = new Array(bins).fill(0);
  for (const v of values) counts[Math.min(bins - 1, Math.floor(v / width))] += 1;
  const overflow = values.filter((v) => v >= bins * width).length;
  return { width, counts, edges: counts.map((_, i) => i * width).concat(bins * width), overflow, unbounded };
}

let shownBins = { edges: [0, 1], digits: 0 }; // what the histogram's axis ticks at

function updateHistogram(items) {
  const bins = histogramBins(items);
  const data = [bins.counts.map((_, i) => (i + 0.5) * bins.width), bins.counts];
  const box = document.getElementById("rul-histogram");
  box.dataset.bins = JSON.stringify(bins);
  const last = fixedHours(bins.edges[bins.edges.length - 1] * 3600);
  document.getElementById("histogram-note").textContent = [
    bins.overflow ? `${bins.overflow} above ${last} h in the last bar` : "",
    bins.unbounded ? `${bins.unbounded} unbounded (wear rate still being learned)` : "",
  ].filter(Boolean).join("; ");
  const digits = (String(Number(bins.width.toPrecision(3))).split(".")[1] ?? "").length;
  shownBins = { edges: bins.edges, digits };
  if (!histogram) {
    histogram = new uPlot({
      width: box.clientWidth || 600, height: 150,
      scales: { x: { time: false, range: () => [0, shownBins.edges.at(-1)] },
                y: { range: (u, lo, hi) => [0, Math.max(1, hi)] } },
      axes: [{ label: "RUL p50, usage h", splits: () => shownBins.edges,
               values: (u, ticks) => ticks.map((t) => t.toFixed(shownBins.digits)) },
             { label: "valves", size: 50, values: (u, ticks) => ticks.map((t) => (Number.isInteger(t) ? t : "")) }],
      legend: { show: false }, cursor: { show: false },
      series: [{}, { label: "valves", fill: "rgba(47, 111, 173, 0.55)", stroke: "#2f6fad",
                     paths: uPlot.paths.bars({ size: [0.92, Infinity] }), points: { show: false } }],
    }, [[], []], box);
    window.addEventListener("resize", () => histogram.setSize({ width: box.clientWidth, height: 150 }));
  }
  histogram.setData(data);
}

function updateSites() {
  const select = document.getElementById("site-filter");
  const sites = [...new Set([...valves.values()].map((v) => v.site).filter(Boolean))].sort();
  const have = [...select.options].map((o) => o.value).filter(Boolean);
  if (sites.join("\n") === have.join("\n")) return;
  select.replaceChildren(el("option", { value: "" }, "all sites"),
                         ...sites.map((s) => el("option", { value: s }, s)));
  select.value = sites.includes(siteFilter) ? siteFilter : "";
}

async function load() {
  const items = [];
  for (let offset = 0; ; offset += 1000) {
    const page = await api("/prognoses", { limit: 1000, offset });
    items.push(...page.items);
    if (items.length >= page.total || !page.items.length) break;
  }
  valves.clear();
  for (const item of items) valves.set(item.valve_id, item);
  updateSites();
  render();
}

let reloadTimer = null;
function reloadSoon() {
  clearTimeout(reloadTimer);
  reloadTimer = setTimeout(() => load().catch(showError), 300);
}

function onPrognosis(message) {
  const item = valves.get(message.valve_id);
  if (!item) return reloadSoon(); // a valve registered after the page loaded
  const p = message.prognosis;
  if ((p.life ?? 1) < (item.life ?? 1)) return; // from a life that has ended
  if (p.life > (item.life ?? 1)) item.life = p.life; // replaced: its new life's first prognosis
  else if (item.prognosis && item.prognosis.samples > p.samples) return; // older than what we show
  item.prognosis = p;
  item.last_t = p.last_t;
  if (p.ne107) item.ne107 = p.ne107;
  if (message.site !== undefined) item.site = message.site;
  scheduleRender();
}

const SCORECARD_EVERY_MS = 15000;

function scoreRow(name, s, valvesCell, className = null) {
  return el("tr", { class: className, dataset: { model: name } },
    el("td", {}, name), el("td", { class: "num" }, valvesCell), el("td", { class: "num" }, String(s.lives)),
    el("td", { class: "num" }, String(s.predictions)), el("td", { class: "num", dataset: { col: "in_alpha" } }, pct(s.in_alpha)),
    el("td", { class: "num" }, num(s.relative_accuracy, 2)),
    el("td", { class: "num", dataset: { col: "coverage" } }, pct(s.coverage90)),
    el("td", { class: "num", dataset: { col: "early_miss" } }, pct(s.early_miss90)),
    el("td", { class: "num", dataset: { col: "scale_needed" } }, num(s.interval_scale_needed90, 2)),
    // a model's setting: the fleet's row, mixing models, has none
    el("td", { class: "num", dataset: { col: "lives_scale" } },
      className === "fleet" ? "" : num(s.lives_interval_scale_suggested, 2)));
}

async function loadScorecard() {
  const card = await api("/scorecard");
  const box = document.getElementById("scorecard");
  const table = box.querySelector("table");
  const empty = card.fleet.lives === 0;
  box.querySelector("[data-role=empty]").hidden = !empty;
  table.hidden = empty;
  if (empty) return;
  table.querySelector("tbody").replaceChildren(
    ...card.models.map((m) => scoreRow(m.model_id, m, String(m.valves))),
    scoreRow("fleet", card.fleet, String(card.valves.length), "fleet"),
  );
}

function showError(error) {
  const box = document.getElementById("fleet-error");
  box.hidden = false;
  box.textContent = `Could not load the fleet: ${error.message}`;
}

function onAlarmMessage(message) {
  onAlarm(message);
  // stale telemetry is raised by the server's clock, not by a batch: refresh the statuses
  if (message.alarm.condition === "stale_telemetry") reloadSoon();
}

async function main() {
  const info = await startPage();
  document.getElementById("fleet").hidden = false;
  setupAlarms({ mayAct: info.can_act });
  for (const th of document.querySelectorAll("#fleet-table th[data-sort]")) {
    th.addEventListener("click", () => {
      sortDir = th.dataset.sort === sortKey ? -sortDir : 1;
      sortKey = th.dataset.sort;
      render();
    });
  }
  document.getElementById("sort-urgency").addEventListener("click", () => {
    sortKey = "urgency";
    sortDir = 1;
    render();
  });
  document.getElementById("site-filter").addEventListener("change", (event) => {
    siteFilter = event.target.value;
    render();
    filterAlarmsBySite(siteFilter);
  });
  await load();
  loadAlarms().catch(showError);
  loadScorecard().catch(showError);
  setInterval(() => loadScorecard().catch(showError), SCORECARD_EVERY_MS);
  // every (re)connection reloads the fleet: events from before the subscription (or while
  // disconnected) are not replayed
  liveStream({ onMessage: onPrognosis, onAlarm: onAlarmMessage, onState: setLiveState,
               onOpen: () => { reloadSoon(); loadAlarms().catch(showError); } });
  setInterval(() => { scheduleRender(); renderAlarms(); }, 5000); // ages move on without new data
}

main().catch(showError);
