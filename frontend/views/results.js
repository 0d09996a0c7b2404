// Results of simulate, ioc and compare jobs, drawn as the paper's figures (Figs. 5, 7-10).
import { api } from "../api.js";
import { BAR_FRACTION, BAR_REACH, conventions, COST_COLORS, COST_SHORT, COSTS, MODEL_COLORS, modelLabel, modelOrder } from "../conventions.js";
import { href } from "../router.js";
import { COLORS, errorBox, figure, fmt, h, table, tabs } from "../ui.js";
import { drawContributionIntervals, drawCrossValidation } from "./assessment.js";
import { trialData } from "./data.js";

const PARAM_LABELS = { rp: "RP (end height / L)", mv_deg: "MV (°)", sipc: "sIPC", joint_coupling_r2: "joint coupling r²" };
const MEASURED = "#111";

function xs(path) {
  return (path || []).map((p) => p[0]);
}
function ys(path) {
  return (path || []).map((p) => p[1]);
}
function column(arr, j) {
  return (arr || []).map((r) => r[j]);
}
const deg = (r) => (r == null ? null : (r * 180) / Math.PI);

// A rows × cols grid of independent axes with a title over each panel. The gaps are fractions
// of a cell, so a grid keeps its proportions whatever its number of rows.
export function subplots(rows, cols, { titles = [], gap: gapCell = 0.18, vgap: vgapCell = 0.3, equal = false, xtitle, ytitle } = {}) {
  const layout = { annotations: [], showlegend: true };
  // gaps only between panels; the first row's titles sit in the top margin
  const gap = (gapCell * 1) / cols;
  const vgap = (vgapCell * 1) / rows;
  const cellW = (1 - gap * (cols - 1)) / cols;
  const cellH = (1 - vgap * (rows - 1)) / rows;
  for (let r = 0; r < rows; r++) {
    for (let c = 0; c < cols; c++) {
      const i = r * cols + c;
      const n = i === 0 ? "" : String(i + 1);
      const x0 = c * (cellW + gap);
      const x1 = x0 + cellW;
      const y1 = 1 - r * (cellH + vgap);
      const y0 = y1 - cellH;
      layout[`xaxis${n}`] = { domain: [x0, x1], anchor: `y${n}`, zeroline: false, title: xtitle && (r === rows - 1 || (titles.length && i + cols >= titles.length)) ? { text: xtitle, standoff: 4 } : undefined };
      layout[`yaxis${n}`] = { domain: [y0, y1], anchor: `x${n}`, zeroline: false, title: ytitle && c === 0 ? { text: ytitle, standoff: 4 } : undefined };
      if (equal) {
        // same metre on both axes; shrink the panel rather than pad the data range
        layout[`yaxis${n}`].scaleanchor = `x${n}`;
        layout[`yaxis${n}`].scaleratio = 1;
        layout[`xaxis${n}`].constrain = "domain";
        layout[`yaxis${n}`].constrain = "domain";
      }
      if (titles[i]) {
        layout.annotations.push({ text: `<b>${titles[i]}</b>`, x: (x0 + x1) / 2, y: y1, xref: "paper", yref: "paper", xanchor: "center", yanchor: "bottom", showarrow: false, font: { size: 12 } });
      }
    }
  }
  const axis = (i) => (i === 0 ? { xaxis: "x", yaxis: "y" } : { xaxis: `x${i + 1}`, yaxis: `y${i + 1}` });
  return { layout, axis };
}

// One x range and one y range for every panel of a grid (paths: arrays of [x, y] points), so
// the panels compare at a glance and, at one metre per metre, all have the same size.
export function shareRanges(layout, panels, paths, extraX = []) {
  const px = [...extraX];
  const py = [];
  for (const path of paths) for (const p of path || []) px.push(p[0]), py.push(p[1]);
  if (!px.length || !py.length) return { span: [1, 1] };
  const span = [Math.max(...px) - Math.min(...px), Math.max(...py) - Math.min(...py)];
  const pad = 0.06 * Math.max(...span);
  for (let i = 0; i < panels; i++) {
    const n = i === 0 ? "" : String(i + 1);
    Object.assign(layout[`xaxis${n}`], { range: [Math.min(...px) - pad, Math.max(...px) + pad], constrain: "domain" });
    Object.assign(layout[`yaxis${n}`], { range: [Math.min(...py) - pad, Math.max(...py) + pad], constrain: "domain" });
  }
  return { span: [span[0] + 2 * pad, span[1] + 2 * pad] };
}

function resultItems(result) {
  return (result && Array.isArray(result.items) ? result.items : []).map((it) => ({ ...it, payload: it.payload || {} }));
}

// ---------------- simulate ----------------

export async function renderSimulate(body, result) {
  await conventions();
  const sols = resultItems(result).map((it) => ({ model: it.model ?? it.payload.model, condition: it.condition ?? it.payload.posture, ...it.payload }));
  if (!sols.length) return body.append(errorBox("The job has no result rows."));
  body.append(
    h(
      "section",
      { class: "card" },
      h("h2", {}, "Solutions"),
      table(
        [
          { key: "model", label: "model" },
          { key: "condition", label: "posture" },
          { key: "converged", label: "converged", fmt: (v) => (v ? "yes" : h("span", { class: "badge s-failed" }, "no")) },
          { key: "status", label: "IPOPT status" },
          { key: "iterations", label: "iterations", num: true },
          { key: "solve_time_s", label: "solve (s)", num: true },
          { key: "cost", label: "cost", num: true },
          { key: "rp", label: "RP", num: true },
          { key: "mv_deg", label: "MV (°)", num: true },
          { key: "sipc", label: "sIPC", num: true },
          { key: "joint_coupling_r2", label: "r²", num: true },
          { key: (r) => r.features?.tpv, label: "TPV", num: true },
          { key: (r) => r.features?.vpeak_vmean, label: "Vpeak/Vmean", num: true },
        ],
        sols,
        { csvName: "simulate_solutions" },
      ),
    ),
  );
  const grid = h("div", { class: "grid2" });
  body.append(grid);
  const key = (s) => `${modelLabel(s.model)} · ${s.condition}`;
  const color = (i) => COLORS[i % COLORS.length];
  figure(grid, {
    id: "fig-sim-paths",
    title: "Hand paths",
    caption: `Shoulder at the origin; the bar at x = ${BAR_FRACTION} L.`,
    traces: [
      ...sols.map((s, i) => ({ x: xs(s.trajectory?.hand), y: ys(s.trajectory?.hand), mode: "lines", name: key(s), line: { color: color(i), width: 2 } })),
      ...barTrace(sols[0]),
    ],
    layout: { xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x", scaleratio: 1 } },
    height: 460,
  });
  figure(grid, {
    id: "fig-sim-contrib",
    title: "Cost contributions αᵢCᵢ / C(α)",
    traces: COSTS.map((c) => ({ type: "bar", name: COST_SHORT[c], x: sols.map((s) => `${modelLabel(s.model)}<br>${s.condition}`), y: sols.map((s) => 100 * (s.contributions?.[c] ?? 0)), marker: { color: COST_COLORS[c] } })),
    layout: { barmode: "stack", yaxis: { title: { text: "%" }, range: [0, 100] } },
    height: 460,
  });
  const speedOf = (s) => {
    const tr = s.trajectory || {};
    const t = tr.t || [];
    const hand = tr.hand || [];
    return t.map((_, k) => {
      const a = Math.max(0, k - 1);
      const b = Math.min(t.length - 1, k + 1);
      const dt = t[b] - t[a];
      return dt > 0 ? Math.hypot(hand[b][0] - hand[a][0], hand[b][1] - hand[a][1]) / dt : 0;
    });
  };
  figure(grid, {
    id: "fig-sim-speed",
    title: "Fingertip speed",
    traces: sols.map((s, i) => ({ x: s.trajectory?.t, y: speedOf(s), mode: "lines", name: key(s), line: { color: color(i) } })),
    layout: { xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "m/s" } } },
    height: 360,
  });
  figure(grid, {
    id: "fig-sim-angles",
    title: "Joint angles",
    traces: sols.flatMap((s, i) => [
      { x: s.trajectory?.t, y: column(s.trajectory?.theta, 0).map(deg), mode: "lines", name: `${key(s)} θ1`, line: { color: color(i) } },
      { x: s.trajectory?.t, y: column(s.trajectory?.theta, 1).map(deg), mode: "lines", name: `${key(s)} θ2`, line: { color: color(i), dash: "dot" } },
    ]),
    layout: { xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "°" } } },
    height: 360,
  });
}

function barTrace(sol) {
  // the bar from an OCP solution's own end point (x = 0.85 L) when no subject record is at hand
  const ex = sol?.endpoint?.x;
  if (ex == null || (sol.target && sol.target !== "bar")) return [];
  const L = ex / BAR_FRACTION;
  return [{ x: [ex, ex], y: [-BAR_REACH * L, BAR_REACH * L], mode: "lines", name: "bar", line: { color: "#666", width: 3 } }];
}

// ---------------- IOC ----------------

function iocPayload(result) {
  const its = resultItems(result);
  // the assessed fit (ioc/assessment: the fit with its uncertainty) first, else the fit
  const it = its.find((x) => x.payload?.weights && (x.payload.uncertainty || x.payload.cross_validation)) || its.find((x) => x.payload && x.payload.weights) || its[0];
  return it ? it.payload : null;
}

const MAX_DRAWN = 12;
// what the search's status means for the weights (reachlab.ioc.result.IocResult.status)
const IOC_STATUS = {
  converged: "converged: the weights are an optimum",
  not_converged: "stopped before an optimum: the best weights seen",
  failed: "failed: no weights",
  stopped: "stopped on request: the best weights seen",
};

// The recorded paths of each condition, from the result's own list of the trials that formed it
// (a label or a start-posture group alike); at most MAX_DRAWN per condition are fetched and drawn.
async function measuredByCondition(conditionTrials) {
  const conds = Object.entries(conditionTrials || {});
  // a trial deleted since the job ran is left out, not the whole condition
  const one = (id) => api(`/trials/${id}`).then((t) => trialData(t).hand, () => null);
  const paths = await Promise.all(conds.map(([, ids]) => Promise.all(ids.slice(0, MAX_DRAWN).map(one))));
  return Object.fromEntries(conds.map(([cond], i) => [cond, paths[i].filter(Boolean)]));
}

export async function renderIoc(body, result, { job }) {
  await conventions();
  const r = iocPayload(result);
  if (!r) return body.append(errorBox("The job has no IOC result."));
  // the recorded paths (one request per trial) come after the figures that do not need them
  renderIocPayload(body, r, { measured: measuredByCondition(r.condition_trials).catch(() => ({})), prefix: "", outcomeShown: job?.outcome === "not_converged" });
}

// outcomeShown: the job's page already says the search is not an optimum (said once)
export function renderIocPayload(body, r, { measured = {}, prefix = "", outcomeShown = false } = {}) {
  const conds = Object.keys(r.contributions || r.fitted || {});
  if (r.status === "failed") {
    body.append(h("div", { class: "error" }, `The IOC search failed: ${r.n_solves ?? 0} OCP solves, no weight vector found.${r.notes?.length ? ` ${r.notes.join(" · ")}` : ""}`));
  } else if (r.status && r.status !== "converged" && !outcomeShown) {
    // capped, a failed step, or a condition failing at the best weights: the best point seen
    body.append(h("div", { class: "notice warn", id: `${prefix}ioc-not-converged` }, h("strong", {}, `Not converged (${r.status}). `), r.status_detail || "", " The weights below are the best seen, not an optimum."));
  }
  body.append(
    h(
      "section",
      { class: "card" },
      h("h2", {}, "Inverse optimal control"),
      h(
        "dl",
        { class: "kv" },
        h("dt", {}, "status"), h("dd", { id: `${prefix}ioc-status` }, `${IOC_STATUS[r.status] || r.status} · ${r.method} · metric ${r.metric}`),
        r.condition_trials ? [h("dt", {}, "conditions (trial ids)"), h("dd", { id: `${prefix}ioc-condition-trials` }, Object.entries(r.condition_trials).map(([c, ids]) => `${c}: ${ids.map((i) => `#${i}`).join(" ")}`).join(" · "))] : null,
        h("dt", {}, "Φ"), h("dd", {}, fmt(r.phi, 5)),
        h("dt", {}, "Table 3 error"), h("dd", {}, `${fmt(r.table3_error_cm, 2)} cm (mean of ½(E_Cart + E_Curv) over the conditions)`),
        h("dt", {}, "outer iterations · solves"), h("dd", {}, `${fmt(r.outer_iterations)} · ${fmt(r.n_solves)} (${fmt(r.failed_solves ?? 0)} failed) in ${fmt(r.wall_time_s, 1)} s`),
        r.fixed ? [h("dt", {}, "fixed weight"), h("dd", {}, r.fixed)] : null,
        r.notes?.length ? [h("dt", {}, "notes"), h("dd", {}, r.notes.join(" · "))] : null,
      ),
    ),
  );
  const grid = h("div", { class: "grid2" });
  body.append(grid);
  const wn = r.weights_normalised || {};
  figure(grid, {
    id: `${prefix}fig-weights`,
    title: "Weights (Fig. 5A / 6A)",
    caption: "The recovered weight vector α, normalised to sum 1 (raw values in the CSV).",
    traces: [{ type: "bar", x: COSTS.map((c) => COST_SHORT[c]), y: COSTS.map((c) => wn[c] ?? 0), marker: { color: COSTS.map((c) => COST_COLORS[c]) }, name: "α (normalised)", customdata: COSTS.map((c) => r.weights?.[c]), hovertemplate: "%{x}: %{y:.3g} (raw %{customdata:.3g})<extra></extra>" }],
    layout: { yaxis: { title: { text: "normalised weight" } }, showlegend: false },
    csv: () => [["cost", "weight", "weight_normalised"], COSTS.map((c) => [c, r.weights?.[c], wn[c]])],
    height: 380,
  });
  const cx = [...conds, ...(r.mean_contributions ? ["mean"] : [])];
  const contrib = (c, k) => (c === "mean" ? r.mean_contributions?.[k] : r.contributions?.[c]?.[k]) ?? 0;
  figure(grid, {
    id: `${prefix}fig-contributions`,
    title: "Cost contributions per condition (Fig. 5B / 6B)",
    caption: "αᵢCᵢ / C(α) of the fitted movement from each start posture.",
    traces: COSTS.map((k) => ({ type: "bar", name: COST_SHORT[k], x: cx, y: cx.map((c) => 100 * contrib(c, k)), marker: { color: COST_COLORS[k] } })),
    layout: { barmode: "stack", yaxis: { title: { text: "contribution (%)" }, range: [0, 100] } },
    height: 380,
  });
  drawContributionIntervals(body, r, prefix);
  drawCrossValidation(body, r, prefix);

  // Fig. 5C: measured vs fitted hand paths, one panel per posture (the recorded paths may still
  // be on their way: the figure is drawn when they are)
  if (conds.length) {
    const cols = Math.min(conds.length, 5);
    const rows = Math.ceil(conds.length / cols);
    const sp = subplots(rows, cols, {
      titles: conds.map((c) => `${c}<br>E_Cart ${fmt(100 * (r.e_cart?.[c] ?? NaN), 1)} cm · E_Curv ${fmt(100 * (r.e_curv?.[c] ?? NaN), 1)} cm`),
      equal: true,
      gap: 0.15,
      xtitle: "x (m)",
      ytitle: "y (m)",
    });
    const fitted = (c) => r.fitted?.[c]?.hand || r.fitted?.[c]?.trajectory?.hand;
    const traces = Promise.resolve(measured).then((byCond) => {
      const out = [];
      conds.forEach((c, i) => {
        const ax = sp.axis(i);
        for (const [j, path] of (byCond[c] || []).entries()) {
          out.push({ ...ax, x: xs(path), y: ys(path), mode: "lines", name: "measured", legendgroup: "measured", showlegend: i === 0 && j === 0, line: { color: "#9aa0a6", width: 1 } });
        }
        const hand = fitted(c);
        out.push({ ...ax, x: xs(hand), y: ys(hand), mode: "lines", name: "fitted", legendgroup: "fitted", showlegend: i === 0, line: { color: COLORS[1], width: 2.5 } });
      });
      shareRanges(sp.layout, conds.length, [...conds.map(fitted), ...Object.values(byCond).flat()]);
      return out;
    });
    const fig = h("div");
    body.append(fig);
    figure(fig, {
      id: `${prefix}fig-fit`,
      title: "Measured vs fitted hand paths (Fig. 5C)",
      caption: `Grey: the recorded trials of the condition (up to ${MAX_DRAWN}); red: the movement predicted with the recovered weights. One scale for every panel.`,
      traces,
      layout: { ...sp.layout, margin: { l: 50, r: 20, t: 40, b: 40 } },
      height: 300 * rows + 60,
    });
    body.append(
      h(
        "section",
        { class: "card" },
        h("h3", {}, "Errors per condition"),
        table(
          [
            { key: "c", label: "condition" },
            { key: "e_cart", label: "E_Cart (cm)", num: true, fmt: (v) => fmt(v, 2) },
            { key: "e_curv", label: "E_Curv (cm)", num: true, fmt: (v) => fmt(v, 2) },
            { key: "phi", label: "Φ of the condition", num: true },
            { key: "rp", label: "fitted RP", num: true },
            { key: "mv", label: "fitted MV (°)", num: true },
            { key: "sipc", label: "fitted sIPC", num: true },
          ],
          conds.map((c) => ({
            c,
            e_cart: r.e_cart?.[c] == null ? null : 100 * r.e_cart[c],
            e_curv: r.e_curv?.[c] == null ? null : 100 * r.e_curv[c],
            phi: r.phi_conditions?.[c],
            rp: r.fitted?.[c]?.rp,
            mv: r.fitted?.[c]?.mv_deg,
            sipc: r.fitted?.[c]?.sipc,
          })),
          { csvName: `${prefix}ioc_errors` },
        ),
      ),
    );
  }
  const hist = r.history || [];
  if (hist.length) {
    const g2 = h("div");
    body.append(g2);
    figure(g2, {
      id: `${prefix}fig-phi`,
      title: "Φ per outer iteration",
      caption: "Φ of every evaluation of the outer search and the best so far.",
      traces: [
        { x: hist.map((e, i) => e.iteration ?? i + 1), y: hist.map((e) => e.phi), mode: "lines+markers", name: "Φ of the evaluation", line: { color: COLORS[0], width: 1 }, marker: { size: 5 } },
        ...(hist.some((e) => e.best_phi != null) ? [{ x: hist.map((e, i) => e.iteration ?? i + 1), y: hist.map((e) => e.best_phi), mode: "lines", name: "best Φ so far", line: { color: COLORS[1], width: 2.5, shape: "hv" } }] : []),
      ],
      layout: { xaxis: { title: { text: "outer iteration" } }, yaxis: { title: { text: "Φ" } } },
      height: 320,
    });
  }
}

// ---------------- compare ----------------

// The compare result may come whole in one row or split over rows (per model / condition):
// merge the compare_models() dictionaries.
export function mergeCompare(result) {
  const payloads = resultItems(result)
    .map((it) => it.payload.compare || it.payload)
    .filter((p) => p && (p.predicted || p.measured));
  if (payloads.length === 1) return payloads[0];
  const out = { models: [], conditions: [], measured: {}, predicted: {}, delta_paths: {}, delta_paths_mean_cm2: {}, parameters: {}, bar_costs: {} };
  for (const p of payloads) {
    out.subject ||= p.subject;
    out.target ||= p.target;
    for (const m of p.models || Object.keys(p.predicted || {})) if (!out.models.includes(m)) out.models.push(m);
    for (const c of p.conditions || Object.keys(p.measured || {})) if (!out.conditions.includes(c)) out.conditions.push(c);
    Object.assign(out.measured, p.measured);
    for (const key of ["predicted", "delta_paths", "bar_costs"]) {
      for (const [m, v] of Object.entries(p[key] || {})) out[key][m] = { ...(out[key][m] || {}), ...v };
    }
    Object.assign(out.delta_paths_mean_cm2, p.delta_paths_mean_cm2);
    for (const [param, byModel] of Object.entries(p.parameters || {})) out.parameters[param] = { ...(out.parameters[param] || {}), ...byModel };
  }
  return out;
}

const COMPARE_VIEWS = [
  ["paths", "Fig. 7 hand paths"],
  ["bar", "Fig. 7 cost along the bar"],
  ["dpaths", "Fig. 8 Δpaths"],
  ["params", "Fig. 9 RP · MV · sIPC · r²"],
  ["profiles", "Fig. 10 angles & speed"],
];

export async function renderCompare(body, result, { id, query, prefix = "", path }) {
  await conventions();
  const c = mergeCompare(result);
  if (!c) return body.append(errorBox("The job has no comparison result."));
  const view = COMPARE_VIEWS.some(([k]) => k === query.view) ? query.view : "paths";
  const base = path || `/jobs/${id}`;
  // the cost along the bar is a tab only when it was computed (an empty tab says nothing);
  // an address that names it still opens the notice saying why there is none
  const hasBar = Object.keys(c.bar_costs || {}).length > 0;
  tabs(body, COMPARE_VIEWS.filter(([k]) => k !== "bar" || hasBar || view === "bar"), view, (k) => href(base, { ...query, view: k }));
  const panel = h("div", { id: "compare-view", "data-view": view });
  body.append(panel);
  const models = modelOrder(c.models || []);
  const conds = c.conditions || Object.keys(c.measured || {});
  const L = c.subject?.L;
  const barX = c.subject?.bar_x ?? (L ? BAR_FRACTION * L : null);
  const reach = c.subject?.bar_reach ?? (L ? BAR_REACH * L : null);
  if (c.status === "cancelled") panel.append(h("div", { class: "notice" }, "The comparison was cancelled: only part of the models were computed."));
  const missing = Object.entries(c.not_converged || {}).filter(([, v]) => v.length);
  if (missing.length) {
    // never averaged in silently: d, r and Δpaths are over the converged predictions only
    panel.append(h("div", { class: "notice warn", id: `${prefix}compare-not-converged` }, h("strong", {}, `${c.n_not_converged} prediction(s) did not converge`), " and are left out of d, r and Δpaths: ", missing.map(([m, cs]) => `${modelLabel(m)} from ${cs.join(", ")}`).join(" · "), "."));
  }
  ({ paths: drawPaths, bar: drawBar, dpaths: drawDeltaPaths, params: drawParams, profiles: drawProfiles })[view](panel, c, { models, conds, barX, reach, query, base, prefix });
}

const condColor = (i) => ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"][i % 6];

function drawPaths(panel, c, { models, conds, barX, reach, prefix }) {
  const cols = models.length <= 3 ? models.length || 1 : models.length === 4 ? 4 : 5;
  const rows = Math.ceil(models.length / cols);
  const sp = subplots(rows, cols, { titles: models.map(modelLabel), equal: true, xtitle: "x (m)", ytitle: "y (m)" });
  // one scale for every panel, so the models compare at a glance
  const showBar = barX != null && c.target !== "point"; // point-to-point: no bar in the task
  const paths = conds.flatMap((cond) => [c.measured?.[cond]?.mean_path, ...models.map((m) => c.predicted?.[m]?.[cond]?.hand)]);
  // the bar's x, but only its stretch near the paths
  const { span } = shareRanges(sp.layout, models.length, paths, showBar ? [barX] : []);
  // rows tall enough that a panel is as wide as its cell at one metre per metre
  const aspect = span[1] / span[0];
  const cellPx = ((panel.clientWidth || 1300) / cols) * 0.82;
  const rowHeight = Math.max(260, Math.min(560, (cellPx * aspect) / 0.7));
  const traces = [];
  models.forEach((m, i) => {
    const ax = sp.axis(i);
    conds.forEach((cond, j) => {
      const meas = c.measured?.[cond]?.mean_path;
      traces.push({ ...ax, x: xs(meas), y: ys(meas), mode: "lines", name: `measured ${cond}`, legendgroup: `m-${cond}`, showlegend: i === 0, line: { color: condColor(j), width: 2, dash: "dot" } });
      const pred = c.predicted?.[m]?.[cond];
      traces.push({ ...ax, x: xs(pred?.hand), y: ys(pred?.hand), mode: "lines", name: `predicted ${cond}`, legendgroup: `p-${cond}`, showlegend: i === 0, line: { color: condColor(j), width: 2.5 }, opacity: pred && pred.converged === false ? 0.35 : 1 });
    });
    if (showBar) traces.push({ ...ax, x: [barX, barX], y: [-reach, reach], mode: "lines", name: "bar", legendgroup: "bar", showlegend: i === 0, line: { color: "#888", width: 3 }, hoverinfo: "skip" });
  });
  figure(panel, {
    id: `${prefix}fig7-paths`,
    title: "Hand paths of every model beside the measured ones (Fig. 7)",
    caption: `Dotted: the measured mean path of each condition; solid: the model's prediction from the same start posture and duration${c.target === "point" ? ", to the measured mean end point (point-to-point)" : `, to the bar at x = ${BAR_FRACTION} L`} (faded if the solver did not converge). Shoulder at the origin.`,
    traces,
    layout: { ...sp.layout, legend: { orientation: "h", y: -0.1 / rows, yanchor: "top" }, margin: { l: 50, r: 10, t: 40, b: 40 } },
    height: rowHeight * rows + 90,
  });
}

function drawBar(panel, c, { conds, prefix }) {
  const bar = c.bar_costs || {};
  const bmodels = Object.keys(bar);
  if (!bmodels.length) {
    panel.append(h("div", { class: "notice", id: "no-bar-costs" }, "This comparison was run without the cost-along-the-bar computation: launch a compare job with bar cost models ticked (a few models; each is one solve per bar point and condition) to draw it."));
    return;
  }
  const sp = subplots(1, bmodels.length, { titles: bmodels.map(modelLabel), gap: 0.2, vgap: 0.15, xtitle: "cost C(α) of the point-to-point movement", ytitle: "height on the bar y (m)" });
  const traces = [];
  const shapes = [];
  bmodels.forEach((m, i) => {
    const ax = sp.axis(i);
    conds.forEach((cond, j) => {
      const b = bar[m]?.[cond];
      if (!b) return;
      traces.push({ ...ax, x: b.cost, y: b.y, mode: "lines+markers", name: cond, legendgroup: cond, showlegend: i === 0, line: { color: condColor(j), width: 2 }, marker: { size: 4 }, connectgaps: false });
      const near = (b.y || []).map((_, k) => (b.near_optimal?.[k] ? k : -1)).filter((k) => k >= 0);
      traces.push({ ...ax, x: near.map((k) => b.cost[k]), y: near.map((k) => b.y[k]), mode: "markers", name: `${cond} within 10 % of the minimum`, legendgroup: cond, showlegend: i === 0, marker: { color: condColor(j), size: 10, symbol: "square", opacity: 0.35 } });
      if (near.length) {
        const ylo = Math.min(...near.map((k) => b.y[k]));
        const yhi = Math.max(...near.map((k) => b.y[k]));
        const n = i === 0 ? "" : String(i + 1);
        shapes.push({ type: "rect", xref: `x${n} domain`, yref: `y${n}`, x0: 0.03 * j, x1: 0.03 * (j + 1), y0: ylo - 0.01, y1: yhi + 0.01, fillcolor: condColor(j), opacity: 0.45, line: { width: 0 } });
      }
      // where the subject actually ended: the measured mean end height
      const end = c.measured?.[cond]?.mean_path?.at(-1);
      if (end) {
        const n = i === 0 ? "" : String(i + 1);
        shapes.push({ type: "line", xref: `x${n} domain`, yref: `y${n}`, x0: 0, x1: 1, y0: end[1], y1: end[1], line: { color: condColor(j), width: 1.5, dash: "dot" } });
      }
    });
  });
  figure(panel, {
    id: `${prefix}fig7-bar`,
    title: "Cost of reaching each point of the bar (Fig. 7)",
    caption: "The bar sampled every few cm. Squares and the band at the left edge: the near-optimal region, cost within 10 % of the minimum. Dotted line: the measured mean end height of the condition.",
    traces,
    layout: { ...sp.layout, shapes, margin: { l: 60, r: 20, t: 40, b: 80 } },
    height: 480,
    csv: () => [["model", "condition", "y", "cost", "near_optimal"], bmodels.flatMap((m) => conds.flatMap((cond) => { const b = bar[m]?.[cond]; return b ? b.y.map((y, k) => [m, cond, y, b.cost[k], b.near_optimal?.[k]]) : []; }))],
  });
}

function drawDeltaPaths(panel, c, { models, conds, prefix }) {
  const dp = c.delta_paths || {};
  const traces = conds.map((cond, j) => ({ type: "bar", name: cond, x: models.map(modelLabel), y: models.map((m) => (dp[m]?.[cond] == null ? null : dp[m][cond] * 1e4)), marker: { color: condColor(j) } }));
  traces.push({ type: "scatter", mode: "markers", name: "mean over conditions", x: models.map(modelLabel), y: models.map((m) => c.delta_paths_mean_cm2?.[m] ?? null), marker: { color: MEASURED, symbol: "diamond", size: 11 } });
  figure(panel, {
    id: `${prefix}fig8-dpaths`,
    title: "Area between predicted and measured paths Δpaths (Fig. 8)",
    caption: "Exact polygon area between each model's path and the measured mean path, per condition (bars) and averaged (diamonds). Lower is better.",
    traces,
    layout: { barmode: "group", yaxis: { title: { text: "Δpaths (cm²)" }, rangemode: "tozero" }, margin: { l: 60, r: 20, t: 30, b: 110 } },
    height: 460,
    csv: () => [["model", ...conds, "mean_cm2"], models.map((m) => [m, ...conds.map((cond) => (dp[m]?.[cond] == null ? null : dp[m][cond] * 1e4)), c.delta_paths_mean_cm2?.[m]])],
  });
  const rows = models.map((m) => ({
    model: m,
    mean: c.delta_paths_mean_cm2?.[m],
    converged: conds.filter((cond) => c.predicted?.[m]?.[cond]?.converged).length,
    ...Object.fromEntries(conds.map((cond) => [cond, dp[m]?.[cond] == null ? null : dp[m][cond] * 1e4])),
  }));
  rows.sort((a, b) => (a.mean ?? Infinity) - (b.mean ?? Infinity));
  panel.append(
    h(
      "section",
      { class: "card" },
      table(
        [
          { key: "model", label: "model", fmt: modelLabel },
          { key: "mean", label: "mean Δpaths (cm²)", num: true, fmt: (v) => fmt(v, 1) },
          ...conds.map((cond) => ({ key: cond, label: `${cond} (cm²)`, num: true, fmt: (v) => fmt(v, 1) })),
          { key: "converged", label: "converged solves", num: true, fmt: (v) => `${v} / ${conds.length}` },
        ],
        rows,
        { csvName: `${prefix}delta_paths`, caption: "Models ranked by mean Δpaths" },
      ),
    ),
  );
}

const PARAMS = ["rp", "mv_deg", "sipc", "joint_coupling_r2"];

function drawParams(panel, c, { models, conds, prefix }) {
  // one condition: one value per panel, so the four panels in one short row
  const one = conds.length === 1;
  const sp = subplots(one ? 1 : 2, one ? 4 : 2, { titles: PARAMS.map((p) => PARAM_LABELS[p]), gap: one ? 0.35 : 0.2, vgap: 0.32 });
  const traces = [];
  PARAMS.forEach((p, i) => {
    const ax = sp.axis(i);
    // ±1 sd over the trials of each condition (results made before the sd existed: no bars)
    const sd = conds.map((cond) => c.measured?.[cond]?.parameters_sd?.[p] ?? null);
    const errorY = sd.some((v) => v !== null) ? { type: "data", array: sd.map((v) => v ?? 0), visible: true, color: MEASURED, thickness: 1.5, width: 6 } : undefined;
    traces.push({ ...ax, x: conds, y: conds.map((cond) => c.measured?.[cond]?.parameters?.[p] ?? null), error_y: errorY, mode: "markers", name: "measured", legendgroup: "measured", showlegend: i === 0, marker: { color: MEASURED, size: 12, symbol: "circle-open", line: { width: 2.5 } } });
    for (const m of models) {
      const pr = c.parameters?.[p]?.[m];
      const pred = pr?.predicted || conds.map((cond) => c.predicted?.[m]?.[cond]?.parameters?.[p] ?? null);
      traces.push({ ...ax, x: conds, y: pred, mode: conds.length > 1 ? "lines+markers" : "markers", name: modelLabel(m), legendgroup: m, showlegend: i === 0, line: { color: MODEL_COLORS[m], width: 1.5 }, marker: { color: MODEL_COLORS[m], size: 7 } });
    }
  });
  figure(panel, {
    id: `${prefix}fig9-params`,
    title: "Task parameters per posture: measured vs predicted (Fig. 9)",
    caption: "RP = end height / L, MV = angle of the start→end vector, sIPC > 0 for a concave path, r² = shoulder–elbow coupling. Open black circles: measured, mean ± 1 sd over the trials.",
    traces,
    layout: { ...sp.layout, legend: { orientation: "v", x: 1.02, y: 1 }, margin: { l: 60, r: 180, t: 40, b: 40 } },
    height: one ? 340 : 640,
  });
  const rows = models.map((m) => {
    // conditions whose prediction converged (the others are out of d and r); older results: –
    const row = { model: m, n: c.parameters?.rp?.[m]?.n };
    for (const p of PARAMS) {
      row[`${p}_d`] = c.parameters?.[p]?.[m]?.d;
      row[`${p}_r`] = c.parameters?.[p]?.[m]?.r;
    }
    return row;
  });
  panel.append(
    h(
      "section",
      { class: "card" },
      table(
        [
          { key: "model", label: "model", fmt: modelLabel },
          { key: "n", label: "conditions used", num: true, fmt: (v) => (v == null ? "–" : `${v} / ${conds.length}`), title: "predictions that converged (the others are left out of d and r)" },
          ...PARAMS.flatMap((p) => [
            { key: `${p}_d`, label: `${p === "joint_coupling_r2" ? "r²" : p === "mv_deg" ? "MV" : p.toUpperCase()} d`, num: true, title: "cumulative squared error over the conditions" },
            { key: `${p}_r`, label: `${p === "joint_coupling_r2" ? "r²" : p === "mv_deg" ? "MV" : p.toUpperCase()} r`, num: true, title: "correlation across conditions (needs ≥ 3)" },
          ]),
        ],
        rows,
        { csvName: `${prefix}fig9_d_r`, caption: "The paper's d (Σ over conditions of (predicted − measured)²) and r (correlation across conditions; – with fewer than 3)" },
      ),
    ),
  );
}

function band(ax, t, mean, sd, color, name, showlegend, group) {
  const up = mean.map((v, k) => v + sd[k]);
  const lo = mean.map((v, k) => v - sd[k]);
  return [
    { ...ax, x: t, y: up, mode: "lines", line: { width: 0 }, showlegend: false, hoverinfo: "skip", legendgroup: group, name: `${name} +1 sd` },
    { ...ax, x: t, y: lo, mode: "lines", line: { width: 0 }, fill: "tonexty", fillcolor: "rgba(80,80,80,0.18)", showlegend: false, hoverinfo: "skip", legendgroup: group, name: `${name} −1 sd` },
    { ...ax, x: t, y: mean, mode: "lines", line: { color, width: 2 }, name, showlegend, legendgroup: group },
  ];
}

function drawProfiles(panel, c, { models, conds, query, base, prefix }) {
  const model = models.includes(query.model) ? query.model : models.includes("hybrid") ? "hybrid" : models[0];
  const sel = h("select", { id: "fig10-model" }, models.map((m) => h("option", { value: m, selected: m === model }, modelLabel(m))));
  sel.addEventListener("change", () => {
    location.hash = href(base, { ...query, view: "profiles", model: sel.value });
  });
  panel.append(h("div", { class: "row", style: { marginBottom: "0.6rem" } }, h("label", { class: "field" }, h("span", {}, "model"), sel)));
  const sp = subplots(conds.length, 3, { titles: conds.flatMap((cond) => [`${cond} · θ1 shoulder (°)`, `${cond} · θ2 elbow (°)`, `${cond} · speed (m/s)`]), gap: 0.2, vgap: 0.35, xtitle: "normalised time" });
  const traces = [];
  conds.forEach((cond, r) => {
    const meas = c.measured?.[cond] || {};
    const t = meas.t || (meas.mean_path || []).map((_, k, a) => k / (a.length - 1));
    const pred = c.predicted?.[model]?.[cond] || {};
    const tp = (pred.hand || []).map((_, k, a) => k / (a.length - 1));
    const panels = [
      [column(meas.theta_mean, 0).map(deg), column(meas.theta_sd, 0).map(deg), column(pred.theta, 0).map(deg)],
      [column(meas.theta_mean, 1).map(deg), column(meas.theta_sd, 1).map(deg), column(pred.theta, 1).map(deg)],
      [meas.speed_mean || [], meas.speed_sd || [], pred.speed || []],
    ];
    panels.forEach(([m, s, p], k) => {
      const ax = sp.axis(r * 3 + k);
      const first = r === 0 && k === 0;
      traces.push(...band(ax, t, m, s.length ? s : m.map(() => 0), MEASURED, "measured mean ± 1 sd", first, "meas"));
      traces.push({ ...ax, x: tp, y: p, mode: "lines", line: { color: MODEL_COLORS[model] || COLORS[1], width: 2.5 }, name: modelLabel(model), showlegend: first, legendgroup: "model" });
    });
  });
  figure(panel, {
    id: `${prefix}fig10-profiles`,
    title: `Joint angles and speed: ${modelLabel(model)} against the data (Fig. 10)`,
    caption: "Grey band: measured mean ± 1 sd over the trials of each condition, time-normalised.",
    traces,
    layout: { ...sp.layout, legend: { orientation: "h", y: -0.25 / conds.length, yanchor: "top" }, margin: { l: 50, r: 20, t: 30, b: 50 } },
    height: Math.max(380, 280 * conds.length + 80),
  });
}
