// The conventions every view shares: the costs C1…C8 and the models (from GET /conventions),
// their labels and colours, the bar's place. Imports only api.js and ui.js; the views import it.
import { api } from "./api.js";
import { fmt } from "./ui.js";

// The costs C1…C8 in the paper's order, the models' weights and the bar's place come from the
// API (GET /conventions, asked once per page): the renderers await conventions() first.
export let COSTS = [];
export let COST_SHORT = {};
let MODEL_ORDER = [];
let MODEL_WEIGHTS = {};
export let BAR_FRACTION = null;
export let BAR_REACH = null; // reachable part of the bar, in units of L
let convLoading = null;

const SHORTER = { angle_acceleration: "angle acc." }; // keeps the C3 label as short as the others

export function conventions() {
  if (!convLoading) {
    convLoading = api("/conventions").then((c) => {
      COSTS = c.costs;
      COST_SHORT = Object.fromEntries(COSTS.map((k, i) => [k, `C${i + 1} ${SHORTER[k] || k.replaceAll("_", " ")}`]));
      MODEL_WEIGHTS = c.models;
      MODEL_ORDER = [...COSTS, ...Object.keys(c.models).filter((m) => !COSTS.includes(m))];
      BAR_FRACTION = c.bar_fraction;
      BAR_REACH = Math.sqrt(1 - BAR_FRACTION ** 2);
      return c;
    });
    convLoading.catch(() => {
      convLoading = null; // asked again by the next view
    });
  }
  return convLoading;
}

// models in the paper's order (C1…C8, then the mixes), unknown names last
export function modelOrder(models) {
  const rank = (m) => (MODEL_ORDER.includes(m) ? MODEL_ORDER.indexOf(m) : MODEL_ORDER.length);
  return [...models].sort((a, b) => rank(a) - rank(b));
}

export const MODEL_COLORS = {
  hand_jerk: "#1f77b4",
  angle_jerk: "#17becf",
  angle_acceleration: "#2ca02c",
  torque_change: "#9467bd",
  torque: "#8c564b",
  geodesic: "#bcbd22",
  energy: "#ff7f0e",
  effort: "#7f7f7f",
  hybrid: "#d62728",
};
// a single cost has the same colour as the single-cost model made of it
export const COST_COLORS = MODEL_COLORS;

// "C3 angle acc.", or a mix as its weights: "hybrid 0.1 C3 + C7"
export function modelLabel(m) {
  if (COST_SHORT[m]) return COST_SHORT[m];
  const w = MODEL_WEIGHTS[m];
  if (!w) return m;
  const terms = COSTS.filter((c) => w[c]).map((c) => `${w[c] === 1 ? "" : `${fmt(w[c], 2).replace(/0+$/, "").replace(/\.$/, "")} `}C${COSTS.indexOf(c) + 1}`);
  return `${m} ${terms.join(" + ")}`;
}
