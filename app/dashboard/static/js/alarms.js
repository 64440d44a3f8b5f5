// The fleet page's alarms panel: the open alarms (active, or cleared but not yet acknowledged),
// most severe first, updated live; acknowledge and silence for keys whose role may.

import { age, el, NE107_LABEL } from "./format.js";
import { api, apiPost } from "./session.js";

const SILENCE_S = 3600;
const SEVERITY_RANK = { failure: 0, check_function: 1, out_of_specification: 2, maintenance_required: 3 };
const CONDITION_LABEL = {
  end_of_life: "past end of life", no_movement: "no movement when commanded", loop_fault: "loop fault (NE 43)",
  stale_telemetry: "stale telemetry", travel_deviation: "travel deviation", stroke_time_warning: "stroke time",
  eol_within_horizon: "end of life within the planning horizon",
};
const alarms = new Map(); // id -> alarm as GET /alarms lists it
let canAct = false;
let siteFilter = "";

const isOpen = (a) => a.state === "active" || !a.acknowledged;
const secondsSince = (iso) => (iso ? (Date.now() - Date.parse(iso)) / 1000 : null);

function compare(a, b) {
  return ((a.state === "active" ? 0 : 1) - (b.state === "active" ? 0 : 1))
    || (SEVERITY_RANK[a.severity] - SEVERITY_RANK[b.severity]) || (b.id - a.id);
}

function actions(alarm) {
  if (!canAct) return null;
  const ack = el("button", { type: "button", dataset: { action: "ack" }, disabled: alarm.acknowledged },
                 "Acknowledge");
  ack.addEventListener("click", () => act(alarm.id, "ack", {}));
  const silence = el("button", { type: "button", class: "secondary", dataset: { action: "silence" },
                                 disabled: alarm.state !== "active", title: "silence for 1 h" }, "Silence 1 h");
  silence.addEventListener("click", () => act(alarm.id, "silence", { for_s: SILENCE_S }));
  return el("td", { class: "actions" }, ack, silence);
}

function row(alarm) {
  const state = alarm.state === "active" ? "active" : "cleared";
  const ack = alarm.acknowledged
    ? el("span", { title: alarm.ack_note ?? "" }, `by ${alarm.acknowledged_by}, ${age(secondsSince(alarm.acknowledged_at))}`)
    : el("span", { class: "unacked" }, "not acknowledged");
  const silenced = alarm.silenced
    ? el("small", { class: "silenced" }, ` silenced until ${new Date(alarm.silenced_until).toLocaleTimeString()}`) : null;
  return el("tr", { dataset: { alarmId: alarm.id, valve: alarm.valve_id, state, severity: alarm.severity,
                               acknowledged: alarm.acknowledged ? "yes" : "no" },
                    class: alarm.silenced ? "silenced" : null },
    el("td", {}, el("span", { class: `ne107 ${alarm.severity}` }, NE107_LABEL[alarm.severity] ?? alarm.severity)),
    el("td", {}, el("a", { href: `/valves/${encodeURIComponent(alarm.valve_id)}` }, alarm.valve_id)),
    el("td", { title: alarm.message, dataset: { col: "condition" } }, CONDITION_LABEL[alarm.condition] ?? alarm.condition,
       el("small", { class: "message" }, ` ${alarm.message}`)),
    el("td", { class: "num" }, age(secondsSince(alarm.raised_at))),
    el("td", { dataset: { col: "state" } }, state, silenced),
    el("td", { dataset: { col: "ack" } }, ack),
    actions(alarm),
  );
}

export function renderAlarms() {
  const box = document.getElementById("alarms");
  const items = [...alarms.values()].filter((a) => isOpen(a) && (!siteFilter || a.site === siteFilter)).sort(compare);
  const table = box.querySelector("table");
  box.querySelector("[data-role=empty]").hidden = items.length > 0;
  table.hidden = items.length === 0;
  box.querySelector("th[data-col=actions]").hidden = !canAct;
  table.querySelector("tbody").replaceChildren(...items.map(row));
  const active = items.filter((a) => a.state === "active").length;
  const unacked = items.filter((a) => !a.acknowledged).length;
  document.getElementById("alarm-count").textContent = items.length
    ? `${active} active, ${unacked} not acknowledged` : "";
}

async function act(id, verb, body) {
  const message = document.querySelector("#alarms [data-role=message]");
  try {
    const alarm = await apiPost(`/alarms/${id}/${verb}`, body);
    alarms.set(alarm.id, alarm);
    message.textContent = "";
  } catch (error) {
    message.textContent = `Could not ${verb === "ack" ? "acknowledge" : "silence"} alarm ${id}: ${error.message}`;
  }
  renderAlarms();
}

export async function loadAlarms() {
  const page = await api("/alarms", { state: "open", limit: 1000 });
  alarms.clear();
  for (const alarm of page.items) alarms.set(alarm.id, alarm);
  renderAlarms();
}

/** A live {"type": "alarm"} message: the alarm as it stands after its transition. */
export function onAlarm(message) {
  const known = alarms.get(message.alarm.id);
  if (known && Date.parse(known.updated_at) > Date.parse(message.alarm.updated_at)) return;
  alarms.set(message.alarm.id, message.alarm);
  renderAlarms();
}

export function setupAlarms({ mayAct }) {
  canAct = mayAct;
  document.getElementById("alarms").hidden = false;
}

export function filterAlarmsBySite(site) {
  siteFilter = site;
  renderAlarms();
}
