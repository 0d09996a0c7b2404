// Result of a design job (reachlab.design): the candidate starts ranked by information, the
// recommended conditions against the paper's five postures, and the figures the library drew.
import { errorBox, figure, fmt, h, table } from "../ui.js";

const pp = (v) => (v == null ? "—" : fmt(100 * v, 3));

function designCard(title, d, id) {
  if (!d) return null;
  const rows = [];
  for (const [rival, widths] of Object.entries(d.predicted || {})) {
    for (const [cost, v] of Object.entries(widths || {})) rows.push({ rival, cost: cost.replaceAll("_", " "), ...v });
  }
  const sep = Object.entries(d.rival_separation || {}).map(([pair, v]) => `${pair}: ${fmt(v.sds_apart, 3)} sd apart`);
  return h(
    "section",
    { class: "card", id },
    h("h2", {}, title),
    h("p", {}, d.conditions.map((c) => `${c.name} (θ1 ${fmt(c.theta0_deg[0], 3)}°, θ2 ${fmt(c.theta0_deg[1], 3)}°, ${fmt(c.duration_s, 3)} s) × ${c.trials}`).join(" · ")),
    sep.length ? h("p", { class: "muted" }, `Rivals' paths over all ${d.trials} trials: ${sep.join("; ")}`) : null,
    table(
      [
        { key: "rival", label: "if true" },
        { key: "cost", label: "cost" },
        { key: (r) => pp(r.share), label: "contribution (%)", num: true },
        { key: (r) => pp(r.predicted_width), label: "predicted interval width (pp)", num: true },
      ],
      rows,
      { csvName: `${id}_widths` },
    ),
  );
}

export async function renderDesign(body, result) {
  const r = result.items?.[0]?.payload;
  if (!r) return body.append(errorBox("The job has no result row."));
  const n = r.noise || {};
  body.append(
    h(
      "section",
      { class: "card", id: "design-summary" },
      h("h2", {}, "Which recordings would tell the rivals apart"),
      h("p", {}, `Rivals: ${Object.keys(r.rivals).join(", ")}; searched costs: ${r.searched.map((c) => c.replaceAll("_", " ")).join(", ")}; budget ${r.budget} trials; ${Math.round(100 * r.level)} % intervals on the contributions at ${r.reference.join(", ")}.`),
      h("p", { class: "muted" }, `Noise ${fmt(1000 * n.sd_m, 3)} mm per coordinate (${n.source}). Criterion: ${r.criterion}.`),
    ),
  );
  for (const [title, d, id] of [["Recommended design", r.recommended, "design-recommended"], ["The paper's five postures, same budget", r.compared, "design-paper"]]) {
    const card = designCard(title, d, id);
    if (card) body.append(card);
  }
  const grid = h("div", { class: "grid2" });
  body.append(grid);
  for (const [key, id] of [["workspace", "fig-design-workspace"], ["paths", "fig-design-paths"]]) {
    const f = r.figures?.[key];
    if (f) figure(grid, { id, title: f.layout?.title?.text || key, traces: f.data, layout: { ...f.layout, title: undefined }, height: 480 });
  }
  const ranked = (r.ranking || []).map((c) => ({ ...c, gap: Object.values(c.gaps || {}).map((g) => fmt(g.sds_apart_per_trial, 2)).join(", ") }));
  body.append(
    h(
      "section",
      { class: "card", id: "design-ranking" },
      h("h2", {}, "Candidates ranked"),
      table(
        [
          { key: "rank", label: "rank", num: true },
          { key: "name", label: "start" },
          { key: (c) => c.theta0_deg.map((v) => fmt(v, 3)).join(", "), label: "θ1, θ2 (°)" },
          { key: "duration_s", label: "T (s)", num: true },
          { key: (c) => (c.converged ? pp(c.predicted_rms_width_if_all_here) : "did not converge"), label: "RMS width if all trials here (pp)", num: true },
          { key: "gap", label: "rivals apart per trial (sd)" },
        ],
        ranked,
        { csvName: "design_ranking" },
      ),
    ),
  );
  if (r.failed_solves?.length) body.append(h("div", { class: "notice" }, `OCPs that did not converge: ${r.failed_solves.map((f) => `${f.rival} from ${f.condition}`).join("; ")}`));
}
