// Signing in (?token=KEY -> sessionStorage, then out of the address bar), API reads with the
// key as a Bearer header, the sign-in form, and the reconnecting live WebSocket.

const STORAGE_KEY = "valve-health.api-key";
export const API = "/api/v1";

export function takeTokenFromAddress() {
  const url = new URL(window.location.href);
  if (!url.searchParams.has("token")) return;
  sessionStorage.setItem(STORAGE_KEY, url.searchParams.get("token"));
  url.searchParams.delete("token");
  window.history.replaceState(window.history.state, "", url.pathname + url.search + url.hash);
}

export const apiKey = () => sessionStorage.getItem(STORAGE_KEY);
export const forgetKey = () => sessionStorage.removeItem(STORAGE_KEY);

export async function api(path, params = {}, { method = "GET", body = undefined } = {}) {
  const url = new URL(API + path, window.location.origin);
  for (const [k, v] of Object.entries(params)) if (v !== null && v !== undefined) url.searchParams.set(k, v);
  const headers = { Accept: "application/json" };
  const key = apiKey();
  if (key) headers.Authorization = `Bearer ${key}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(url, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (!response.ok) {
    let message = `${response.status} ${response.statusText}`;
    try {
      const body = await response.json();
      const detail = Array.isArray(body.detail) ? body.detail[0]?.msg : body.detail;
      if (detail) message = detail;
    } catch { /* not JSON */ }
    const error = new Error(message);
    error.status = response.status;
    throw error;
  }
  return response.json();
}

/** POST a JSON body -> the answer's JSON (errors as from ``api``). */
export const apiPost = (path, body) => api(path, {}, { method: "POST", body });

// -> {auth_required, role, can_read, can_act}; GET /session always answers 200 (no console noise)
export const session = () => api("/session");

const refusal = (info) => (info.role ? `A key with role "${info.role}" may not read the fleet.`
                                      : "That key is not known.");

/** Resolve once the browser holds a key that may read (or none is needed). */
export async function signIn() {
  let info = await session();
  if (info.can_read) return info;
  const form = document.getElementById("sign-in");
  const message = form.querySelector("[data-role=message]");
  message.textContent = apiKey() ? refusal(info) : "";
  form.hidden = false;
  form.querySelector("input").focus();
  return new Promise((resolve) => {
    form.addEventListener("submit", async function onSubmit(event) {
      event.preventDefault();
      sessionStorage.setItem(STORAGE_KEY, form.querySelector("input").value.trim());
      info = await session();
      if (!info.can_read) {
        message.textContent = refusal(info);
        return;
      }
      form.removeEventListener("submit", onSubmit);
      form.hidden = true;
      form.reset();
      resolve(info);
    });
  });
}

export function showSignOut(info) {
  const link = document.getElementById("sign-out");
  if (!link || !info.auth_required) return;
  link.hidden = false;
  link.addEventListener("click", (event) => {
    event.preventDefault();
    forgetKey();
    window.location.reload();
  });
}

/** What every page does first: take a ?token= key, sign in, offer sign-out; -> session info. */
export async function startPage() {
  takeTokenFromAddress();
  const info = await signIn();
  showSignOut(info);
  return info;
}

/**
 * Open /api/v1/ws with the key and filter; reconnect with back-off; prognoses go to
 * ``onMessage``, alarm transitions to ``onAlarm``. ``onOpen`` runs on every
 * (re)connection, after the server's hello: reload state there, events may have been missed.
 */
export function liveStream({ valveId = null, site = null, onMessage, onAlarm, onOpen, onState }) {
  let delay = 500;
  let socket = null;
  let stopped = false;
  const connect = () => {
    const url = new URL(`${API}/ws`, window.location.href);
    url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
    if (apiKey()) url.searchParams.set("token", apiKey());
    if (valveId) url.searchParams.set("valve_id", valveId);
    if (site) url.searchParams.set("site", site);
    onState?.("connecting");
    socket = new WebSocket(url);
    socket.addEventListener("message", (event) => {
      const message = JSON.parse(event.data);
      if (message.type === "hello") {
        delay = 500;
        onState?.("live");
        onOpen?.();
      } else if (message.type === "prognosis") {
        onMessage(message);
      } else if (message.type === "alarm") {
        onAlarm?.(message);
      }
    });
    socket.addEventListener("close", () => {
      if (stopped) return;
      onState?.("reconnecting");
      setTimeout(connect, delay);
      delay = Math.min(delay * 2, 10000);
    });
  };
  connect();
  return { close() { stopped = true; socket?.close(); } };
}

export function setLiveState(state) {
  const badge = document.getElementById("live-state");
  if (!badge) return;
  badge.textContent = state;
  badge.dataset.state = state;
}
