// How sure are we (reachlab.ioc.uncertainty): the bootstrap intervals and identifiability ranges
// beside the contributions, and the cross-validation across postures, from an ioc result's
// "uncertainty", "identifiability" and "cross_validation" (a study: per subject, in its aggregate).
import { figure, fmt, h, table } from "../ui.js";
import { COST_COLORS, COST_SHORT, COSTS, modelLabel } from "../conventions.js";

const BOOT_DX = -0.15; // x offsets of the interval kinds beside each cost's bar
const RANGE_DX = 0.15;
const BIAS_DX = -0.3;
const pct = (v) => (v == null ? null : 100 * v);

// An interval as a scatter trace: marker at the median (or the fit), error bars to low / high.
function intervalTrace(name, xs, mid, low, high, { color = "#111", symbol = "diamond", dash = false } = {}) {
  return {
    type: "scatter",
    mode: "markers",
    name,
    x: xs,
    y: mid,
    marker: { color, symbol, size: 8 },
    error_y: {
      type: "data",
      symmetric: false,
      array: mid.map((m, i) => (m == null || high[i] == null ? 0 : high[i] - m)),
      arrayminus: mid.map((m, i) => (m == null || low[i] == null ? 0 : m - low[i])),
      color,
      thickness: dash ? 1.5 : 2,
      width: 5,
    },
    customdata: low.map((l, i) => [l, high[i]]),
    hovertemplate: `${name} %{customdata[0]:.1f}–%{customdata[1]:.1f} % (mid %{y:.1f} %)<extra></extra>`,
  };
}

// The fit's mean contribution per cost (bars), its bootstrap interval (median marker, error
// bars low–high) and its identifiability range (min–max over the mixes within the Φ floor).
// the floor, as after_bootstrap reports it: trial-to-trial noise at the optimum; with a noise
// term per mix (noise_per_mix) mixes farther away carry more
function floorParts(ident) {
  if (ident.phi_floor_noise == null) return "";
  const own = ident.noise_per_mix && ident.phi_threshold_max > ident.phi_threshold
    ? `; each mix is judged with its own noise term, the largest floor of an accepted mix ${mm(ident.phi_threshold_max - ident.phi_optimum)}`
    : "";
  return `: noise ${mm(ident.phi_floor_noise)} at the optimum${own}`;
}

const mm = (metres) => `${fmt(1000 * metres, 2)} mm`; // Φ1 is in metres

export function drawContributionIntervals(parent, r, prefix = "") {
  const unc = r.uncertainty?.contributions;
  const ident = r.identifiability?.status === "failed" ? null : r.identifiability;
  if (r.uncertainty && !unc) parent.append(h("div", { class: "notice warn", id: `${prefix}uncertainty-failed` }, `The bootstrap has no usable resample (${r.uncertainty.status}): no interval to draw.`));
  if (!unc && !ident) return;
  const idx = COSTS.map((_, i) => i);
  const traces = [
    { type: "bar", name: "fit", x: idx, y: COSTS.map((c) => pct(r.mean_contributions?.[c] ?? 0)), marker: { color: COSTS.map((c) => COST_COLORS[c]), opacity: 0.55 }, width: 0.6, hovertemplate: "fit %{y:.1f} %<extra></extra>" },
  ];
  if (unc) {
    const get = (k) => COSTS.map((c) => pct(unc[c]?.[k]));
    traces.push(intervalTrace(`bootstrap ${Math.round(100 * (r.uncertainty.level ?? 0.9))} % interval`, idx.map((i) => i + BOOT_DX), get("median"), get("low"), get("high")));
  }
  // the bias check (reachlab.ioc.uncertainty.bias): the interval moved by the fit's bias
  const bias = r.bias?.intervals && Object.keys(r.bias.intervals).length ? r.bias : null;
  if (bias) {
    const get = (k) => COSTS.map((c) => pct(bias.intervals[c]?.[k]));
    traces.push(intervalTrace("corrected for the fit's bias", idx.map((i) => i + BIAS_DX), get("estimate"), get("low"), get("high"), { color: "#2ca02c", symbol: "square" }));
  }
  if (ident) {
    const lo = COSTS.map((c) => pct(ident[c]?.min));
    const hi = COSTS.map((c) => pct(ident[c]?.max));
    const mid = COSTS.map((c) => pct(ident[c]?.optimum ?? r.mean_contributions?.[c]));
    traces.push(intervalTrace("identifiability range", idx.map((i) => i + RANGE_DX), mid, lo, hi, { color: "#d62728", symbol: "circle", dash: true }));
  }
  const u = r.uncertainty || {};
  const captionBits = [
    unc ? `Black: median and ${Math.round(100 * (u.level ?? 0.9))} % confidence interval (bootstrap percentile) over ${u.used ?? "?"} of ${u.bootstrap ?? "?"} bootstrap resamples of the trials (${u.status ?? "?"}${u.not_converged ? `; ${u.not_converged} refits did not converge and count at the best point they reached` : ""}).` : null,
    bias ? `Green: the same interval corrected for the fit's bias, estimated from ${bias.used} of ${bias.simulations} recordings simulated at the fit and fitted from scratch (${bias.status}${bias.notes?.length ? `; ${bias.notes.join("; ")}` : ""}).` : null,
    r.bias && !bias ? `No bias correction: ${r.bias.status}${r.bias.notes?.length ? ` (${r.bias.notes.join("; ")})` : ""}.` : null,
    ident?.phi_floor != null ? `Red: the identifiability range, not a confidence interval: the range over the mixes whose Φ is within the floor ${mm(ident.phi_floor)} of the optimum (the data cannot tell them apart)${floorParts(ident)}.` : null,
  ];
  figure(parent, {
    id: `${prefix}fig-contribution-intervals`,
    title: "Mean contributions: how sure are we",
    caption: captionBits.filter(Boolean).join(" "),
    traces,
    layout: { xaxis: { tickvals: idx, ticktext: COSTS.map((c) => COST_SHORT[c]), range: [-0.6, COSTS.length - 0.4] }, yaxis: { title: { text: "contribution (%)" }, rangemode: "tozero" }, barmode: "overlay" },
    csv: () => [["cost", "fit", "boot_median", "boot_low", "boot_high", "bias", "corrected", "corrected_low", "corrected_high", "ident_min", "ident_max", "trades_with"], COSTS.map((c) => [c, r.mean_contributions?.[c], unc?.[c]?.median, unc?.[c]?.low, unc?.[c]?.high, r.bias?.estimate?.[c], bias?.intervals?.[c]?.estimate, bias?.intervals?.[c]?.low, bias?.intervals?.[c]?.high, ident?.[c]?.min, ident?.[c]?.max, ident?.[c]?.max_trades_with ?? ident?.[c]?.min_trades_with ?? ""])],
    height: 380,
  });
  const vague = ident?.not_identifiable || [];
  if (vague.length) {
    parent.append(h("div", { class: "notice warn", id: `${prefix}not-identifiable` }, vague.map((v) => {
      const t = v.trades_with;
      return `${COST_SHORT[v.cost] || v.cost} is not identifiable from these conditions (anywhere in ${fmt(100 * v.min, 0)}–${fmt(100 * v.max, 0)} %)${t ? `: it trades with ${COST_SHORT[t] || t}` : ""}.`;
    }).join(" ")));
  }
  if (ident) {
    const rows = COSTS.filter((c) => ident[c]?.searched).map((c) => ({ c, ...ident[c] }));
    parent.append(
      h(
        "section",
        { class: "card", id: `${prefix}identifiability` },
        h("h3", {}, "Identifiability ranges"),
        table(
          [
            { key: "c", label: "cost", fmt: (v) => COST_SHORT[v] },
            { key: "min", label: "min (%)", num: true, fmt: (v) => fmt(pct(v), 1) },
            { key: "optimum", label: "fit (%)", num: true, fmt: (v) => fmt(pct(v), 1) },
            { key: "max", label: "max (%)", num: true, fmt: (v) => fmt(pct(v), 1) },
            { key: (x) => [x.min_trades_with, x.max_trades_with].filter(Boolean).map((t) => COST_SHORT[t] || t).join(" · "), label: "trades with" },
          ],
          rows,
          { csvName: `${prefix}identifiability`, caption: `Mixes with Φ ≤ ${fmt(ident.phi_threshold, 4)} (optimum ${fmt(ident.phi_optimum, 4)} + floor ${fmt(ident.phi_floor, 3)}); ${ident.status}.` },
        ),
      ),
    );
  }
}

// Leave one posture out: Φ1 of the left-out posture for the fit and for each single-cost model.
export function drawCrossValidation(parent, r, prefix = "") {
  const cv = r.cross_validation;
  if (!cv || !Object.keys(cv).length) return;
  const conds = Object.keys(cv);
  const models = Object.keys(cv[conds[0]].single_cost_phi || {});
  const rows = conds.map((c) => ({ c, fit: cv[c].phi, best: cv[c].best_single_cost, wins: cv[c].fit_beats_every_single_cost, ...Object.fromEntries(models.map((m) => [`m_${m}`, cv[c].single_cost_phi[m]])) }));
  parent.append(
    h(
      "section",
      { class: "card", id: `${prefix}cross-validation` },
      h("h3", {}, "Cross-validation across postures"),
      table(
        [
          { key: "c", label: "left out" },
          { key: "fit", label: "Φ1 fit", num: true, fmt: (v) => fmt(v, 4) },
          ...models.map((m) => ({ key: `m_${m}`, label: `Φ1 ${modelLabel(m)}`, num: true, fmt: (v) => fmt(v, 4) })),
          { key: "best", label: "best single cost", fmt: (v) => (v ? modelLabel(v) : "–") },
          { key: "wins", label: "fit beats all", fmt: (v) => (v ? "yes" : "no") },
        ],
        rows,
        { csvName: `${prefix}cross_validation`, caption: "Fit on the other postures, predict the left-out one: its Φ1 = E_Cart + E_Curv (m), lower is better." },
      ),
    ),
  );
  figure(parent, {
    id: `${prefix}fig-cross-validation`,
    title: "Cross-validation: Φ1 of the left-out posture",
    traces: [
      { type: "bar", name: "fit", x: conds, y: conds.map((c) => cv[c].phi), marker: { color: "#111" } },
      ...models.map((m) => ({ type: "bar", name: modelLabel(m), x: conds, y: conds.map((c) => cv[c].single_cost_phi[m]), marker: { color: COST_COLORS[m] || "#d62728" } })),
    ],
    layout: { barmode: "group", yaxis: { title: { text: "Φ1 (m)" }, type: "log" } },
    height: 320,
  });
}

// A study subject's assessment lives in its own part (subject/<id>/assessment): with its IOC.
export function withAssessments(result) {
  const items = result?.items || [];
  const byPart = Object.fromEntries(items.map((it) => [it.part, it.payload || {}]));
  return {
    ...result,
    items: items.map((it) => {
      const extra = byPart[`${it.part}/assessment`];
      return extra && it.payload?.ioc ? { ...it, payload: { ...it.payload, ioc: { ...it.payload.ioc, ...extra } } } : it;
    }),
  };
}

// Fig. 6B's companion: each subject's mean contribution of one cost with its bootstrap interval.
export function drawStudyIntervals(parent, agg, prefix = "") {
  const iv = agg.contribution_intervals;
  if (!iv || !Object.keys(iv).length) return;
  const subjects = Object.keys(iv);
  const traces = COSTS.filter((c) => subjects.some((s) => (iv[s][c]?.high ?? 0) > 0)).map((c) => {
    const get = (k) => subjects.map((s) => pct(iv[s][c]?.[k]));
    return { ...intervalTrace(COST_SHORT[c], subjects, get("median"), get("low"), get("high"), { color: COST_COLORS[c] }), mode: "markers" };
  });
  figure(parent, {
    id: `${prefix}fig6b-intervals`,
    title: "Contributions per subject with bootstrap intervals",
    caption: "Median and percentile interval of each cost's mean contribution over the bootstrap resamples of each subject's trials.",
    traces,
    layout: { yaxis: { title: { text: "contribution (%)" }, rangemode: "tozero" }, margin: { l: 60, r: 20, t: 30, b: 90 } },
    height: 380,
  });
}
