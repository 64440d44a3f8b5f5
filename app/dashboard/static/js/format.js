// Numbers as the dashboard shows them: usage hours, percentages, ages, status names.

export const HOUR_S = 3600;
export const STALE_AFTER_S = 300; // last telemetry older than this stands out

export function num(value, digits = 2) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  const abs = Math.abs(value);
  if (abs !== 0 && (abs < 0.01 || abs >= 1e5)) return value.toExponential(digits - 1 > 0 ? digits - 1 : 1);
  if (abs >= 100) return value.toFixed(0);
  if (abs >= 10) return value.toFixed(Math.max(digits - 1, 0));
  return value.toFixed(digits);
}

/** A finite number, or null (NaN, infinities, null and undefined). */
export const finite = (v) => (Number.isFinite(v) ? v : null);

export const hours = (seconds) => (seconds === null || seconds === undefined ? null : seconds / HOUR_S);

/** Usage hours in fixed notation (a RUL of 7 s reads 0.00 h, not 1.9e-3). */
export function fixedHours(seconds) {
  const h = hours(seconds);
  if (h === null || !Number.isFinite(h)) return "–";
  return h.toFixed(h < 10 ? 2 : h < 100 ? 1 : 0);
}
/** A RUL percentile of a prognosis in usage hours; "unbounded" where the draws it rests on never
 * reach end of life (the API sends those as null with rul_unbounded_reason). */
export function rulHours(prognosis, key) {
  const value = finite(prognosis?.rul_s?.[key]);
  if (value === null && prognosis?.rul_unbounded_reason) return "unbounded";
  return fixedHours(value);
}

/** A "nice" step (1, 2, 2.5 or 5 times a power of ten) of at least ``raw``. */
export function niceStep(raw) {
  if (!(raw > 0)) return 1;
  const power = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 2.5, 5, 10].map((m) => m * power).find((s) => s >= raw * (1 - 1e-9));
}

export const pct = (fraction) => (Number.isFinite(fraction) ? `${Math.round(fraction * 100)}%` : "–");

export function age(seconds) {
  if (!Number.isFinite(seconds)) return "never";
  if (seconds < 0) seconds = 0;
  if (seconds < 90) return `${Math.round(seconds)} s ago`;
  if (seconds < 5400) return `${Math.round(seconds / 60)} min ago`;
  if (seconds < 172800) return `${Math.round(seconds / 3600)} h ago`;
  return `${Math.round(seconds / 86400)} d ago`;
}

export const STATUS_LABEL = {
  no_data: "no data", learning: "learning", tracking: "tracking", end_of_life: "end of life",
};

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  node.append(...children.filter((c) => c !== null && c !== undefined));
  return node;
}

// NAMUR NE 107 categories, most severe first
export const NE107_RANK = { failure: 0, check_function: 1, out_of_specification: 2, maintenance_required: 3, good: 4 };
export const NE107_LABEL = {
  failure: "failure", check_function: "function check", out_of_specification: "out of specification",
  maintenance_required: "maintenance required", good: "good",
};
