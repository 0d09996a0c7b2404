// Across subjects: contributions per subject (Fig. 6B), Table 3's IOC errors, Table 2's movement
// features with the ANOVA of posture, Figs. 8-9 over subjects. From a study job's aggregate
// (reachlab.study.aggregate); without one, assembled from the subjects' IOC jobs and trials.
import { api, items, listAll } from "../api.js";
import { href } from "../router.js";
import { clear, COLORS, errorBox, figure, fmt, h, mean, sd, table, tabs } from "../ui.js";
import { drawStudyIntervals, withAssessments } from "./assessment.js";
import { conventions, COST_COLORS, COST_SHORT, COSTS, MODEL_COLORS, modelLabel, modelOrder } from "../conventions.js";
import { renderCompare, renderIocPayload } from "./results.js";

const TABLE2 = [
  ["md", "MD (s)"],
  ["pv", "PV (m/s)"],
  ["mean_velocity", "mean velocity (m/s)"],
  ["tpv", "TPV"],
  ["vpeak_vmean", "Vpeak/Vmean"],
  ["cd", "CD (m)"],
  ["rp", "RP (/L)"],
  ["mv_deg", "MV (°)"],
  ["sipc", "sIPC"],
];
const PARAM_LABELS = { rp: "RP", mv_deg: "MV", sipc: "sIPC", joint_coupling_r2: "r²" };

function aggregateOf(result) {
  const its = Array.isArray(result?.items) ? result.items : [];
  for (const it of its) {
    const p = it.payload || {};
    if (p.table2 || p.contributions) return p.aggregate || p;
    if (p.aggregate) return p.aggregate;
  }
  return null;
}

// A study job: the aggregate, or (?subject=NAME) one subject's IOC and model comparison.
export async function renderStudy(body, result, { id, query = {} } = {}) {
  await conventions();
  const agg = aggregateOf(result);
  const perSubject = (withAssessments(result)?.items || []).map((it) => it.payload || {}).filter((p) => p.ioc && p.compare);
  const names = perSubject.map((p) => p.subject?.name ?? "?");
  const current = names.includes(query.subject) ? query.subject : "";
  if (id != null && perSubject.length) {
    const sel = h(
      "select",
      { id: "study-subject" },
      h("option", { value: "" }, "study summary (all subjects)"),
      names.map((n) => h("option", { value: n, selected: n === current }, `subject ${n}`)),
    );
    sel.addEventListener("change", () => {
      location.hash = href(`/jobs/${id}`, sel.value ? { subject: sel.value, part: "ioc" } : {});
    });
    body.append(h("div", { class: "row card" }, h("label", { class: "field" }, h("span", {}, "show"), sel)));
  }
  if (current) {
    const sub = perSubject[names.indexOf(current)];
    const part = query.part === "compare" ? "compare" : "ioc";
    tabs(body, [["ioc", "IOC (Fig. 5)"], ["compare", "model comparison (Figs. 7–10)"]], part, (k) => href(`/jobs/${id}`, { subject: current, part: k }));
    const panel = h("div");
    body.append(panel);
    if (part === "ioc") {
      const measured = Object.fromEntries(Object.entries(sub.compare.measured || {}).map(([c, m]) => [c, m.paths || [m.mean_path]]));
      renderIocPayload(panel, sub.ioc, { measured });
    } else {
      await renderCompare(panel, { items: [{ payload: sub.compare }] }, { id, query, path: `/jobs/${id}` });
    }
    return;
  }
  if (!agg) {
    body.append(errorBox("The study job has no aggregate result yet."));
    return;
  }
  if (id != null) {
    // the server's own report: one HTML page with the figures, and the tables as CSV
    body.append(
      h(
        "div",
        { class: "row card", id: "study-report" },
        h("span", { class: "muted" }, "Report:"),
        h("a", { href: `/jobs/${id}/report.html`, target: "_blank" }, "HTML with the figures"),
        ["table2", "table3", "contributions", "delta_paths"].map((t) => h("a", { href: `/jobs/${id}/report/${t}.csv`, download: `study-${id}-${t}.csv` }, `${t}.csv`)),
      ),
    );
  }
  drawStudy(body, agg);
}

function pm(stat, digits = 3) {
  if (!stat || stat.mean == null) return "–";
  return `${fmt(stat.mean, digits)} ± ${fmt(stat.sd ?? 0, digits)}`;
}

// reachlab.stats.AnovaResult.to_dict(): f, p, df_between, df_within, different_pairs (Scheffé)
function anovaText(a) {
  if (!a) return "–";
  const F = a.f ?? a.F;
  const p = a.p;
  const df = a.df_between != null ? `(${a.df_between}, ${a.df_within})` : "";
  const pText = p == null ? "–" : p < 1e-4 ? p.toExponential(1) : fmt(p, 4);
  return `F${df} = ${fmt(F, 2)}, p = ${pText}${p != null && p < (a.alpha ?? 0.05) ? " *" : ""}`;
}

function posthocText(a) {
  if (!a) return "";
  if (Array.isArray(a.different_pairs)) return a.different_pairs.map((pr) => pr.join("–")).join(", ");
  const ph = a.posthoc_scheffe || a.posthoc;
  if (!ph || typeof ph !== "object") return "";
  const pairs = [];
  const keys = Object.keys(ph);
  keys.forEach((i, k) => {
    for (const j of keys.slice(k + 1)) if (ph[i]?.[j] < 0.05) pairs.push(`${i}–${j}`);
  });
  return pairs.join(", ");
}

export function drawStudy(body, agg, prefix = "") {
  const subjects = agg.subjects || Object.keys(agg.contributions || {});
  const conds = agg.conditions || [];
  const grid = h("div", { class: "grid2" });
  body.append(grid);

  if (!subjects.length) {
    grid.append(h("div", { class: "notice" }, "No subject has a finished IOC yet: Fig. 6B and Table 3 appear once one has."));
  } else {
    // Fig. 6B: mean contributions per subject
    const contrib = agg.contributions || {};
    figure(grid, {
      id: `${prefix}fig6b-contributions`,
      title: "Cost contributions per subject (Fig. 6B)",
      caption: "αᵢCᵢ / C(α), averaged over the subject's conditions, from each subject's IOC.",
      traces: COSTS.map((c) => ({ type: "bar", name: COST_SHORT[c], x: subjects, y: subjects.map((s) => 100 * (contrib[s]?.[c] ?? 0)), marker: { color: COST_COLORS[c] } })),
      layout: { barmode: "stack", yaxis: { title: { text: "contribution (%)" }, range: [0, 100] }, margin: { l: 60, r: 20, t: 30, b: 90 } },
      height: 420,
      csv: () => [["subject", ...COSTS], subjects.map((s) => [s, ...COSTS.map((c) => contrib[s]?.[c])])],
    });
    drawStudyIntervals(grid, agg, prefix);

    // Table 3
    const t3 = agg.table3_error_cm || {};
    const t3vals = subjects.map((s) => t3[s]).filter((v) => v != null);
    figure(grid, {
      id: `${prefix}table3-errors`,
      title: "IOC error per subject (Table 3)",
      caption: `(1/n) Σ ½ (E_Cart + E_Curv) over the conditions; mean ${fmt(mean(t3vals), 2)} ± ${fmt(sd(t3vals), 2)} cm (paper: 1.7 – 6.5 cm).`,
      traces: [{ type: "bar", x: subjects, y: subjects.map((s) => t3[s] ?? null), marker: { color: COLORS[0] }, name: "error (cm)" }],
      layout: { yaxis: { title: { text: "error (cm)" }, rangemode: "tozero" }, showlegend: false, margin: { l: 60, r: 20, t: 30, b: 90 } },
      height: 420,
      csv: () => [["subject", "error_cm"], subjects.map((s) => [s, t3[s]])],
    });
  }

  // Table 2 with the ANOVA
  const t2 = agg.table2 || {};
  const t2rows = TABLE2.filter(([k]) => t2[k]).map(([k, label]) => ({
    k,
    label,
    ...Object.fromEntries(conds.map((c) => [c, t2[k].by_condition?.[c]])),
    anova: t2[k].anova,
  }));
  body.append(
    h(
      "section",
      { class: "card", id: `${prefix}table2` },
      h("h2", {}, "Movement features per posture (Table 2)"),
      table(
        [
          { key: "label", label: "feature" },
          ...conds.map((c) => ({ key: c, label: `${c} (mean ± sd)`, num: true, fmt: (v) => pm(v, 3), csv: (r) => (r[c] ? `${r[c].mean} ± ${r[c].sd}` : "") })),
          { key: "anova", label: "one-way ANOVA of posture", fmt: anovaText, csv: (r) => anovaText(r.anova) },
          { key: "anova", label: "Scheffé p < 0.05", wrap: true, fmt: (v) => posthocText(v) || "–", csv: (r) => posthocText(r.anova) },
        ],
        t2rows,
        { csvName: `${prefix}table2`, caption: `n = ${agg.table2_subjects ?? subjects.length} subjects; * p < 0.05`, empty: "No feature table in this result." },
      ),
    ),
  );

  // Figs. 8-9 over subjects
  const notConverged = Object.entries(agg.ioc_not_converged || {});
  if (notConverged.length) {
    body.append(h("div", { class: "notice warn", id: `${prefix}study-ioc-not-converged` }, h("strong", {}, `IOC not converged for ${notConverged.length} subject(s): `), notConverged.map(([s, v]) => `${s} (${v.status}${v.detail ? `: ${v.detail}` : ""})`).join(" · ")));
  }
  const dp = agg.delta_paths_cm2 || {};
  const excluded = Object.entries(dp).filter(([, v]) => v?.n_not_converged);
  if (excluded.length) {
    body.append(h("div", { class: "notice warn", id: `${prefix}study-excluded` }, "Predictions that did not converge, left out of Δpaths and of d and r (count over subjects and conditions): ", excluded.map(([m, v]) => `${modelLabel(m)} ${v.n_not_converged}`).join(" · "), "."));
  }
  const models = modelOrder(Object.keys(dp)); // C1…C8 then the hybrid, not the result's order
  if (models.length) {
    const g2 = h("div", { class: "grid2" });
    body.append(g2);
    figure(g2, {
      id: `${prefix}fig8-study`,
      title: "Δpaths per model over subjects (Fig. 8)",
      caption: "Mean + 1 sd over subjects; the bar below stops at 0 (an area is never negative).",
      traces: [{ type: "bar", x: models.map(modelLabel), y: models.map((m) => dp[m]?.mean ?? null), error_y: { type: "data", array: models.map((m) => dp[m]?.sd ?? 0), arrayminus: models.map((m) => Math.min(dp[m]?.sd ?? 0, dp[m]?.mean ?? 0)), visible: true }, marker: { color: models.map((m) => MODEL_COLORS[m]) }, name: "Δpaths" }],
      layout: { yaxis: { title: { text: "Δpaths (cm², mean ± sd)" }, rangemode: "tozero" }, showlegend: false, margin: { l: 60, r: 20, t: 30, b: 110 } },
      height: 420,
    });
    const f9 = agg.fig9 || {};
    const params = Object.keys(f9);
    figure(g2, {
      id: `${prefix}fig9-study`,
      title: "Error d per model and parameter over subjects (Fig. 9)",
      caption: "Mean over subjects of the cumulative squared error d, each parameter scaled by its largest model value.",
      traces: params.map((p, i) => {
        const vals = models.map((m) => f9[p]?.[m]?.d?.mean ?? null);
        const top = Math.max(...vals.filter((v) => v != null), 1e-12);
        return { type: "bar", name: PARAM_LABELS[p] || p, x: models.map(modelLabel), y: vals.map((v) => (v == null ? null : v / top)), customdata: vals, hovertemplate: "%{x}: d = %{customdata:.3g}<extra></extra>", marker: { color: COLORS[i] } };
      }),
      layout: { barmode: "group", yaxis: { title: { text: "d / max d" } }, margin: { l: 60, r: 20, t: 30, b: 110 } },
      height: 420,
      csv: () => [["model", ...params.flatMap((p) => [`${p}_d_mean`, `${p}_r_mean`])], models.map((m) => [m, ...params.flatMap((p) => [f9[p]?.[m]?.d?.mean, f9[p]?.[m]?.r?.mean])])],
    });
  }

  if (models.length && agg.fig9) {
    const f9 = agg.fig9;
    const params = Object.keys(f9);
    body.append(
      h(
        "section",
        { class: "card", id: `${prefix}fig9-table` },
        table(
          [
            { key: "m", label: "model", fmt: modelLabel },
            ...params.flatMap((p) => [
              { key: (r) => f9[p]?.[r.m]?.d, label: `${PARAM_LABELS[p] || p} d`, num: true, fmt: (v) => pm(v, 3), csv: (r) => f9[p]?.[r.m]?.d?.mean },
              { key: (r) => f9[p]?.[r.m]?.r, label: `${PARAM_LABELS[p] || p} r`, num: true, fmt: (v) => pm(v, 2), csv: (r) => f9[p]?.[r.m]?.r?.mean },
            ]),
          ],
          models.map((m) => ({ m })),
          { csvName: `${prefix}fig9_study`, caption: "d and r per model, mean ± sd over subjects (r needs ≥ 3 conditions per subject)" },
        ),
      ),
    );
  }

  if (agg.recovery) {
    const rec = agg.recovery;
    body.append(
      h(
        "section",
        { class: "card", id: "study-recovery" },
        h("h2", {}, "Was the generating mix recovered?"),
        // each group's counts over its own subjects: typical and atypical mixes are not mixed
        recoveryGroups(rec).map(([group, g]) =>
          h(
            "p",
            { id: `${prefix}recovery-${group}` },
            `${group === "typical" ? "Typical" : "Atypical"} mixes: ${g.recovered} of ${g.total} subjects within 5 percentage points.`,
            g.missed && g.asWell != null
              ? ` Of the ${g.missed} missed, ${g.asWell} ${g.asWell === 1 ? "has" : "have"} a fitted mix whose movements match the recordings at least as well as the generating mix's (Φ fitted ≤ Φ true): there the recordings cannot tell the two mixes apart.`
              : "",
          ),
        ),
        h("p", { class: "hint" }, `Median largest gap over the ${recoveryGroups(rec).reduce((a, [, g]) => a + g.total, 0)} subjects: ${fmt(rec.median_max_abs_difference_pp, 1)} pp.`),
        rec.truth_not_converged
          ? h("div", { class: "notice warn", id: `${prefix}truth-not-converged` }, `${rec.truth_not_converged} subject(s) left out of these counts: the generating mix's own solve did not converge in some condition, so its "true" contributions are not an optimum's.`)
          : null,
        table(
          [
            { key: "s", label: "subject" },
            { key: "gap", label: "largest |Δ contribution| (pp)", num: true, fmt: (v) => fmt(v, 1) },
            { key: "ok", label: "within 5 pp", fmt: (v) => (v ? "yes" : "no") },
            { key: "phiFit", label: "Φ fitted", num: true, fmt: (v) => fmt(v, 6) },
            { key: "phiTrue", label: "Φ of the true mix", num: true, fmt: (v) => fmt(v, 6) },
            { key: "atypical", label: "atypical mix", fmt: (v) => (v ? "yes" : "") },
            { key: "truthOk", label: "true mix converged", fmt: (v) => (v === false ? h("span", { class: "badge o-not-converged" }, "no") : "yes") },
          ],
          Object.entries(rec.per_subject || {}).map(([s, v]) => ({ s, gap: v.max_abs_difference_pp, ok: v.recovered_within_5pp, phiFit: v.phi_fitted, phiTrue: v.phi_true, atypical: v.atypical, truthOk: v.truth_converged })),
          { csvName: `${prefix}recovery` },
        ),
      ),
    );
  }
}

// The recovery counts per kind of generating mix, over the subjects whose true mix converged
// (as the aggregate's typical_recovered / typical_total, which count the typical ones only).
function recoveryGroups(rec) {
  const per = Object.values(rec.per_subject || {}).filter((v) => v.truth_converged !== false);
  const out = [];
  for (const group of ["typical", "atypical"]) {
    const of = per.filter((v) => Boolean(v.atypical) === (group === "atypical"));
    if (!of.length) continue;
    const missed = of.filter((v) => !v.recovered_within_5pp);
    const known = missed.every((v) => v.fits_as_well_as_truth !== undefined);
    out.push([group, { total: of.length, recovered: of.length - missed.length, missed: missed.length, asWell: known ? missed.filter((v) => v.fits_as_well_as_truth).length : null }]);
  }
  return out;
}

// Without a study job: each subject's latest succeeded IOC job and its trials' features.
async function assembled(subjects) {
  const jobs = items(await api("/jobs?kind=ioc&status=succeeded"));
  const latest = new Map();
  for (const j of jobs.sort((a, b) => a.id - b.id)) if (j.subject_id != null) latest.set(String(j.subject_id), j);
  const names = new Map(subjects.map((s) => [String(s.id), s.name]));
  const agg = { subjects: [], conditions: [], contributions: {}, table3_error_cm: {}, table2: {} };
  for (const [sid, job] of latest) {
    const res = await api(`/jobs/${job.id}/result`);
    const p = (res.items || []).map((i) => i.payload).find((x) => x && x.weights);
    if (!p) continue;
    const name = names.get(sid) || `#${sid}`;
    agg.subjects.push(name);
    agg.contributions[name] = p.mean_contributions || {};
    agg.table3_error_cm[name] = p.table3_error_cm;
  }
  // Table 2: per-subject means of the trials' features, then mean ± sd across subjects
  const trials = await listAll("/trials");
  const per = {}; // feature -> condition -> subject -> [values]
  for (const t of trials) {
    if (!t.condition) continue;
    for (const [k] of TABLE2) {
      const v = t.features?.[k];
      if (v == null) continue;
      (((per[k] ||= {})[t.condition] ||= {})[t.subject_id] ||= []).push(v);
    }
  }
  const conds = new Set();
  for (const [k, byCond] of Object.entries(per)) {
    agg.table2[k] = { by_condition: {}, anova: null };
    for (const [c, bySubj] of Object.entries(byCond)) {
      conds.add(c);
      const means = Object.values(bySubj).map((v) => mean(v));
      agg.table2[k].by_condition[c] = { mean: mean(means), sd: sd(means), n: means.length };
    }
  }
  agg.conditions = [...conds].sort();
  agg.table2_subjects = new Set(trials.filter((t) => t.condition).map((t) => t.subject_id)).size;
  return agg;
}

export async function studyView(ctx) {
  const { main, query } = ctx;
  // a study named in the address: its result is asked for beside the list of studies
  const early = /^\d+$/.test(query.job || "") ? api(`/jobs/${query.job}/result`) : null;
  early?.catch(() => {});
  conventions().catch(() => {});
  const studies = items(await api("/jobs?kind=study")).sort((a, b) => b.id - a.id);
  const done = studies.filter((j) => j.status === "succeeded");
  const chosen = query.job ? studies.find((j) => String(j.id) === query.job) : done[0];
  const sel = h(
    "select",
    { id: "study-job" },
    h("option", { value: "" }, "assembled from the subjects' IOC jobs"),
    studies.map((j) => h("option", { value: j.id, selected: chosen && j.id === chosen.id }, `study job ${j.id} (${j.status})`)),
  );
  sel.addEventListener("change", () => {
    location.hash = href("/study", sel.value ? { job: sel.value } : { job: "none" });
  });
  const body = h("div", { id: "study-body" });
  clear(main, h("h1", {}, "Across subjects"), h("div", { class: "row card" }, h("label", { class: "field" }, h("span", {}, "source"), sel), chosen ? h("a", { href: href(`/jobs/${chosen.id}`) }, `open job ${chosen.id} →`) : null), body);
  if (chosen && query.job !== "none") {
    if (chosen.status !== "succeeded") {
      body.append(h("div", { class: "notice" }, `Study job ${chosen.id} is ${chosen.status} (${Math.round(100 * (chosen.progress?.fraction || 0))} %).`));
      return;
    }
    let result = String(chosen.id) === query.job && early ? await early : null;
    if (!result?.complete) result = await api(`/jobs/${chosen.id}/result`); // (read before it finished)
    await renderStudy(body, result, { id: chosen.id });
  } else {
    sel.value = "";
    const subjects = items(await api("/subjects"));
    const [agg] = await Promise.all([assembled(subjects), conventions()]);
    if (!agg.subjects.length && !agg.conditions.length) {
      body.append(h("div", { class: "notice" }, "No study job and no finished IOC job yet: launch one from the Jobs page."));
      return;
    }
    body.append(h("p", { class: "muted" }, "Assembled in the browser from each subject's latest IOC job and the stored trials (no ANOVA: run a study job for it)."));
    drawStudy(body, agg);
  }
}
