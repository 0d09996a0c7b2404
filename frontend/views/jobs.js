// Jobs: the live list (auto-refresh, progress, cancel), the launch forms, and one job's page
// (live progress, then its result drawn by kind).
import { api, items } from "../api.js";
import { href, setQuery } from "../app.js";
import {
  clear,
  errorBox,
  field,
  figure,
  fmt,
  fmtTime,
  h,
  progressBar,
  statusBadge,
  table,
} from "../ui.js";
import { renderCompare, renderIoc, renderSimulate } from "./results.js";
import { renderStudy } from "./study.js";

export const COST_NAMES = [
  "hand_jerk",
  "angle_jerk",
  "angle_acceleration",
  "torque_change",
  "torque",
  "geodesic",
  "energy",
  "effort",
];
export const COST_LABELS = {
  hand_jerk: "C1 hand jerk",
  angle_jerk: "C2 angle jerk",
  angle_acceleration: "C3 angle acceleration",
  torque_change: "C4 torque change",
  torque: "C5 torque",
  geodesic: "C6 geodesic",
  energy: "C7 energy",
  effort: "C8 effort",
};
export const MODEL_NAMES = [...COST_NAMES, "hybrid"];
export const POSTURES = ["P1", "P2", "P3", "P4", "P5"];
const ACTIVE = new Set(["queued", "running"]);

export function progressText(p) {
  if (!p) return "";
  const bits = [];
  if (p.message) bits.push(p.message);
  if (p.iteration != null) bits.push(`outer iteration ${p.iteration}`);
  if (p.phi != null) bits.push(`Φ = ${fmt(p.phi, 4)}`);
  return bits.join(" · ");
}

function jobProgress(job) {
  const p = job.progress || {};
  let f = p.fraction;
  if (f == null && job.parts_total) f = job.parts_done / job.parts_total;
  if (job.status === "succeeded") f = 1;
  return f ?? 0;
}

async function cancelJob(id, after) {
  try {
    await api(`/jobs/${id}`, { method: "DELETE" });
  } catch (err) {
    alert(err.message);
  }
  after();
}

// ---------------- the list ----------------

export async function jobsView(ctx) {
  const { main, query, onLeave, alive } = ctx;
  const subjects = items(await api("/subjects"));
  const names = new Map(subjects.map((s) => [String(s.id), s.name]));
  const state = { status: query.status || "", kind: query.kind || "", subject_id: query.subject_id || "" };
  const opt = (vals, cur, all) => [h("option", { value: "" }, all), vals.map((v) => h("option", { value: v, selected: v === cur }, v))];
  const statusSel = h("select", { id: "job-status-filter" }, opt(["queued", "running", "succeeded", "failed", "cancelled"], state.status, "any status"));
  const kindSel = h("select", { id: "job-kind-filter" }, opt(["simulate", "ioc", "compare", "study"], state.kind, "any kind"));
  const auto = h("input", { type: "checkbox", checked: true, id: "auto-refresh" });
  const holder = h("div", { id: "jobs-table" });
  const stamp = h("span", { class: "muted" });

  async function load() {
    setQuery(state);
    const qs = new URLSearchParams();
    if (state.status) qs.set("status", state.status);
    if (state.kind) qs.set("kind", state.kind);
    let jobs;
    try {
      jobs = items(await api(`/jobs${qs.size ? `?${qs}` : ""}`));
    } catch (err) {
      clear(holder, errorBox(err));
      return;
    }
    if (!alive()) return;
    if (state.subject_id) jobs = jobs.filter((j) => String(j.subject_id) === state.subject_id);
    jobs.sort((a, b) => b.id - a.id);
    clear(
      holder,
      table(
        [
          { key: "id", label: "id", num: true, fmt: (v) => h("a", { href: href(`/jobs/${v}`) }, v) },
          { key: "kind", label: "kind" },
          { key: (j) => names.get(String(j.subject_id)) ?? j.subject_id, label: "subject" },
          { key: "status", label: "status", fmt: (v) => statusBadge(v) },
          {
            key: (j) => jobProgress(j),
            label: "progress",
            fmt: (v, j) => h("div", { class: "row", style: { flexWrap: "nowrap" } }, progressBar(v), h("span", { class: "muted" }, progressText(j.progress))),
            csv: (j) => jobProgress(j),
          },
          { key: "attempts", label: "attempts", num: true },
          { key: "created_at", label: "created", fmt: fmtTime },
          { key: "finished_at", label: "finished", fmt: fmtTime },
          {
            key: "id",
            label: "",
            csv: false,
            fmt: (v, j) =>
              h(
                "span",
                { class: "row" },
                h("a", { href: href(`/jobs/${v}`) }, j.status === "succeeded" ? "result" : "open"),
                ACTIVE.has(j.status) ? h("button", { class: "small danger", onclick: () => cancelJob(v, load) }, "cancel") : null,
              ),
          },
        ],
        jobs,
        { csvName: "jobs", caption: `${jobs.length} jobs`, empty: "No job yet: launch one below." },
      ),
    );
    stamp.textContent = `updated ${new Date().toLocaleTimeString(undefined, { hour12: false })}`;
  }
  statusSel.addEventListener("change", () => { state.status = statusSel.value; load(); });
  kindSel.addEventListener("change", () => { state.kind = kindSel.value; load(); });
  const timer = setInterval(() => { if (auto.checked) load(); }, 2000);
  onLeave(() => clearInterval(timer));

  clear(
    main,
    h("h1", {}, "Jobs"),
    h(
      "section",
      { class: "card" },
      h("div", { class: "row" }, field("status", statusSel), field("kind", kindSel), h("label", { class: "checks" }, h("label", {}, auto, "auto-refresh (2 s)")), h("span", { class: "spacer" }), stamp),
      h("div", { style: { marginTop: "0.6rem" } }, holder),
    ),
    launchForms(subjects, state.subject_id, query.launch || "compare"),
  );
  load();
}

// ---------------- launch forms ----------------

function checks(name, values, checked, labels = {}) {
  return h(
    "div",
    { class: "checks", "data-name": name },
    values.map((v) => h("label", {}, h("input", { type: "checkbox", name, value: v, checked: checked.includes(v) }), labels[v] || v)),
  );
}

function checkedValues(form, name) {
  return [...form.querySelectorAll(`input[name="${name}"]:checked`)].map((i) => i.value);
}

function subjectSelect(subjects, current, id) {
  return h(
    "select",
    { name: "subject_id", id },
    h("option", { value: "" }, "choose…"),
    subjects.map((s) => h("option", { value: s.id, selected: String(s.id) === String(current) }, `${s.name} (#${s.id})`)),
  );
}

function numberOrUndefined(v) {
  return v === "" || v == null ? undefined : Number(v);
}

function launchForms(subjects, currentSubject, which) {
  const msg = h("div", { id: "launch-msg" });
  const forms = {
    simulate: () => {
      const f = h(
        "form",
        { id: "form-simulate" },
        h("div", { class: "row" }, field("subject", subjectSelect(subjects, currentSubject, "simulate-subject"), "optional: default anthropometry"), field("nodes", h("input", { name: "nodes", type: "number", min: "5", step: "1", placeholder: "default" })), field("target", h("select", { name: "target" }, h("option", { value: "bar" }, "bar"), h("option", { value: "point" }, "point")))),
        h("fieldset", {}, h("legend", {}, "models"), checks("models", MODEL_NAMES, ["hybrid"])),
        h("fieldset", {}, h("legend", {}, "postures"), checks("conditions", POSTURES, POSTURES)),
      );
      f.collect = () => {
        const d = new FormData(f);
        return {
          kind: "simulate",
          subject_id: numberOrUndefined(d.get("subject_id")),
          params: { models: checkedValues(f, "models"), conditions: checkedValues(f, "conditions"), nodes: numberOrUndefined(d.get("nodes")), target: d.get("target") },
        };
      };
      return f;
    },
    ioc: () => {
      const f = h(
        "form",
        { id: "form-ioc" },
        h(
          "div",
          { class: "row" },
          field("subject", subjectSelect(subjects, currentSubject, "ioc-subject"), "its trials, labelled by condition"),
          field("metric", h("select", { name: "metric" }, h("option", { value: "phi1" }, "Φ1 (E_Cart + E_Curv)"), h("option", { value: "phi2" }, "Φ2 (GMM likelihood)"))),
          field("method", h("select", { name: "method" }, h("option", { value: "bilevel" }, "bi-level"), h("option", { value: "single_level" }, "single-level"))),
          field("starts", h("input", { name: "starts", type: "number", min: "1", step: "1", value: "1" })),
          field("max outer iterations", h("input", { name: "max_iterations", type: "number", min: "1", step: "1", placeholder: "default" })),
          field("nodes", h("input", { name: "nodes", type: "number", min: "5", step: "1", placeholder: "default" })),
        ),
        h("fieldset", {}, h("legend", {}, "costs in the search"), checks("costs", COST_NAMES, COST_NAMES, COST_LABELS)),
      );
      f.collect = () => {
        const d = new FormData(f);
        return {
          kind: "ioc",
          subject_id: numberOrUndefined(d.get("subject_id")),
          params: {
            metric: d.get("metric"),
            method: d.get("method"),
            costs: checkedValues(f, "costs"),
            starts: numberOrUndefined(d.get("starts")),
            max_iterations: numberOrUndefined(d.get("max_iterations")),
            nodes: numberOrUndefined(d.get("nodes")),
          },
        };
      };
      return f;
    },
    compare: () => {
      const f = h(
        "form",
        { id: "form-compare" },
        h(
          "div",
          { class: "row" },
          field("subject", subjectSelect(subjects, currentSubject, "compare-subject"), "the measured trials"),
          field("nodes", h("input", { name: "nodes", type: "number", min: "5", step: "1", placeholder: "default", id: "compare-nodes" }), "fewer = faster"),
          field("bar step (m)", h("input", { name: "bar_step", type: "number", min: "0.005", step: "any", placeholder: "0.03", id: "compare-bar-step" }), "Fig. 7 cost along the bar"),
        ),
        h("fieldset", {}, h("legend", {}, "models"), checks("models", MODEL_NAMES, MODEL_NAMES)),
        h("fieldset", {}, h("legend", {}, "conditions (empty: all of the subject's)"), h("input", { name: "conditions", id: "compare-conditions", placeholder: "e.g. P1,P2", style: { width: "20rem" } })),
      );
      f.collect = () => {
        const d = new FormData(f);
        const conds = String(d.get("conditions") || "").split(",").map((s) => s.trim()).filter(Boolean);
        return {
          kind: "compare",
          subject_id: numberOrUndefined(d.get("subject_id")),
          params: { models: checkedValues(f, "models"), conditions: conds.length ? conds : undefined, nodes: numberOrUndefined(d.get("nodes")), bar_step: numberOrUndefined(d.get("bar_step")) },
        };
      };
      return f;
    },
    study: () => {
      const f = h(
        "form",
        { id: "form-study" },
        h("p", { class: "muted" }, "Every subject: the per-subject IOC and the comparison of all nine models, then the study-level tables."),
        h("div", { class: "row" }, field("nodes", h("input", { name: "nodes", type: "number", min: "5", step: "1", placeholder: "default" }))),
      );
      f.collect = () => ({ kind: "study", params: { nodes: numberOrUndefined(new FormData(f).get("nodes")) } });
      return f;
    },
  };
  const body = h("div");
  const submit = h("button", { class: "primary", id: "launch-button", type: "button" }, "Launch");
  let current = forms[which] ? which : "compare";
  let form;
  const tabBar = h("div", { class: "tabs" });
  function show(kind) {
    current = kind;
    form = forms[kind]();
    clear(tabBar, Object.keys(forms).map((k) => h("a", { href: "javascript:void 0", class: k === kind ? "active" : "", id: `launch-tab-${k}`, onclick: (e) => { e.preventDefault(); show(k); } }, k)));
    clear(body, form);
    clear(msg);
  }
  submit.addEventListener("click", async () => {
    const payload = form.collect();
    // drop the fields left empty so the API applies its own defaults
    for (const k of Object.keys(payload.params)) if (payload.params[k] === undefined) delete payload.params[k];
    if (payload.subject_id === undefined) delete payload.subject_id;
    submit.disabled = true;
    try {
      const job = await api("/jobs", { method: "POST", json: payload });
      clear(msg, h("div", { class: "notice" }, `Job ${job.id} (${job.kind}) queued. `, h("a", { href: href(`/jobs/${job.id}`), id: "launched-link" }, "Follow it →")));
    } catch (err) {
      clear(msg, errorBox(err));
    } finally {
      submit.disabled = false;
    }
  });
  show(current);
  return h("section", { class: "card", id: "launch" }, h("h2", {}, "Launch a job"), tabBar, body, h("div", { class: "row", style: { marginTop: "0.6rem" } }, submit), msg);
}

// ---------------- one job ----------------

export async function jobView(ctx) {
  const { main, params, query, onLeave, alive } = ctx;
  const id = params[0];
  const head = h("div");
  const body = h("div", { id: "job-result" });
  clear(main, head, body);
  let rendered = false;
  const phiSeen = new Map();

  async function tick() {
    let job;
    try {
      job = await api(`/jobs/${id}`);
    } catch (err) {
      clear(head, errorBox(err));
      return true;
    }
    if (!alive()) return true;
    const p = job.progress || {};
    if (p.iteration != null && p.phi != null) phiSeen.set(p.iteration, p.phi);
    const f = jobProgress(job);
    clear(
      head,
      h("div", { class: "row" }, h("h1", {}, `Job ${job.id} · ${job.kind}`), statusBadge(job.status), h("span", { class: "spacer" }), ACTIVE.has(job.status) ? h("button", { class: "danger", id: "cancel-job", onclick: () => cancelJob(id, tick) }, "Cancel") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result.csv`, download: `job_${id}.csv` }, "Result CSV") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result`, target: "_blank" }, "Result JSON") : null),
      h(
        "section",
        { class: "card" },
        h("div", { class: "progress big", id: "job-progress", "data-fraction": f }, h("div", { class: "bar", style: { width: `${(100 * f).toFixed(1)}%` } }), h("span", { class: "pct" }, `${Math.round(100 * f)} %`)),
        h("p", { class: "muted", id: "job-progress-text" }, progressText(p) || (job.parts_total ? `${job.parts_done} of ${job.parts_total} parts` : "")),
        h(
          "dl",
          { class: "kv" },
          h("dt", {}, "subject"), h("dd", {}, job.subject_id != null ? h("a", { href: href("/trials", { subject_id: job.subject_id }) }, `#${job.subject_id}`) : "–"),
          h("dt", {}, "parameters"), h("dd", { class: "mono" }, JSON.stringify(job.params || {})),
          h("dt", {}, "created / started / finished"), h("dd", {}, `${fmtTime(job.created_at)} / ${fmtTime(job.started_at)} / ${fmtTime(job.finished_at)}`),
          h("dt", {}, "attempts · worker"), h("dd", {}, `${fmt(job.attempts)} · ${job.worker || "–"}`),
        ),
        job.error ? errorBox(job.error) : null,
      ),
    );
    if (job.status === "running" && job.kind === "ioc" && phiSeen.size && !rendered) {
      // Φ as it comes in, before the result exists
      clear(body);
      const xs = [...phiSeen.keys()].sort((a, b) => a - b);
      figure(body, { id: "fig-phi-live", title: "Φ per outer iteration (live)", traces: [{ x: xs, y: xs.map((k) => phiSeen.get(k)), mode: "lines+markers", name: "Φ" }], layout: { xaxis: { title: { text: "outer iteration" } }, yaxis: { title: { text: "Φ" } } }, height: 300 });
    }
    if (job.status === "succeeded" && !rendered) {
      rendered = true;
      clear(body, h("p", { class: "muted" }, "Loading the result…"));
      try {
        const result = await api(`/jobs/${id}/result`);
        if (!alive()) return true;
        clear(body);
        const render = { simulate: renderSimulate, ioc: renderIoc, compare: renderCompare, study: renderStudy }[job.kind];
        await render(body, result, { job, query, id });
        body.dataset.ready = "1";
      } catch (err) {
        console.warn(err);
        clear(body, errorBox(err));
      }
    }
    return !ACTIVE.has(job.status);
  }
  const done = await tick();
  if (!done) {
    const timer = setInterval(async () => {
      if (await tick()) clearInterval(timer);
    }, 1000);
    onLeave(() => clearInterval(timer));
  }
}
