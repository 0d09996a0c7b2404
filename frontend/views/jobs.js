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
  if (p.iteration != null) bits.push(`outer iteration ${p.iteration}`);
  if (p.phi != null && !(p.message || "").includes("Φ")) bits.push(`Φ = ${fmt(p.phi, 4)}`);
  if (p.message) bits.push(p.message);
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
  const subjSel = h(
    "select",
    { id: "job-subject-filter" },
    h("option", { value: "" }, "any subject"),
    subjects.map((x) => h("option", { value: x.id, selected: String(x.id) === state.subject_id }, x.name)),
  );
  const auto = h("input", { type: "checkbox", checked: true, id: "auto-refresh" });
  const holder = h("div", { id: "jobs-table" });
  const stamp = h("span", { class: "muted" });

  async function load() {
    setQuery(state);
    const qs = new URLSearchParams();
    if (state.status) qs.set("status", state.status);
    if (state.kind) qs.set("kind", state.kind);
    if (state.subject_id) qs.set("subject_id", state.subject_id);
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
            fmt: (v, j) =>
              h(
                "div",
                { class: "row nowrap" },
                progressBar(v),
                j.status === "failed" && j.error
                  ? h("span", { class: "bad-text", title: j.error }, j.error.length > 90 ? `${j.error.slice(0, 90)}…` : j.error)
                  : h("span", { class: "muted" }, progressText(j.progress)),
              ),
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
                { class: "row nowrap" },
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
  subjSel.addEventListener("change", () => { state.subject_id = subjSel.value; load(); });
  const timer = setInterval(() => { if (auto.checked) load(); }, 2000);
  onLeave(() => clearInterval(timer));

  clear(
    main,
    h("h1", {}, "Jobs"),
    h(
      "section",
      { class: "card" },
      h("div", { class: "row" }, field("status", statusSel), field("kind", kindSel), field("subject", subjSel), h("label", { class: "checks" }, h("label", {}, auto, "auto-refresh (2 s)")), h("span", { class: "spacer" }), stamp),
      h("div", { style: { marginTop: "0.6rem" } }, holder),
    ),
    launchForms(subjects, state.subject_id, query.launch || "compare"),
  );
  load();
}

// ---------------- launch forms ----------------
// Each input carries the name of the job parameter it sets. The forms read the API's own
// OpenAPI schema and show (and send) only the parameters this server accepts, so they follow
// the API as it grows instead of provoking 422s for unknown fields.

// What backend/schemas.py accepts today, used when /openapi.json does not describe the params.
const KNOWN_PARAMS = {
  simulate: ["models", "conditions", "target", "end_point", "nodes", "energy", "duration"],
  ioc: ["trial_ids", "metric", "method", "costs", "fixed", "starts", "target", "max_evaluations", "nodes"],
  compare: ["models", "trial_ids", "target", "nodes", "bar_cost_models", "bar_step"],
  study: ["subject_ids", "ioc_method", "metric", "target", "models", "max_evaluations"],
};
let schemaCache = null;
async function paramSchemas() {
  if (!schemaCache) {
    schemaCache = api("/openapi.json")
      .then((doc) => doc?.components?.schemas || {})
      .catch(() => ({}))
      .then((all) => {
        const pick = (kind, name) =>
          all[name] ? new Set(Object.keys(all[name].properties || {})) : KNOWN_PARAMS[kind] && new Set(KNOWN_PARAMS[kind]);
        return { simulate: pick("simulate", "SimulateParams"), ioc: pick("ioc", "IocParams"), compare: pick("compare", "CompareParams"), study: pick("study", "StudyParams") };
      });
  }
  return schemaCache;
}

function checks(name, values, checked, labels = {}) {
  const box = h(
    "div",
    { class: "checks", "data-name": name },
    values.map((v) => h("label", {}, h("input", { type: "checkbox", name, value: v, checked: checked.includes(v) }), labels[v] || v)),
  );
  return box;
}

const checkedIn = (el) => [...el.querySelectorAll("input[type=checkbox]:checked")].map((i) => i.value);
const num = (el) => (el.value === "" ? undefined : Number(el.value));
const text = (el) => (el.value === "" ? undefined : el.value);

// A labelled input bound to job parameter `key`; `read` turns the input into the value sent.
function param(key, label, input, { hint, read = text, legend = false } = {}) {
  const wrap = legend
    ? h("fieldset", { "data-param": key }, h("legend", {}, label), input, hint ? h("small", { class: "muted" }, hint) : null)
    : h("label", { class: "field", "data-param": key }, h("span", {}, label), input, hint ? h("small", {}, hint) : null);
  wrap.read = () => read(input);
  return wrap;
}

function subjectSelect(subjects, current, id) {
  return h(
    "select",
    { name: "subject_id", id },
    h("option", { value: "" }, "choose…"),
    subjects.map((s) => h("option", { value: s.id, selected: String(s.id) === String(current) }, `${s.name} (#${s.id})`)),
  );
}

// The subject's trials as checkboxes; all ticked means "the API's default" (every labelled trial).
function trialPicker(id) {
  const box = h("div", { class: "checks", id }, h("span", { class: "muted" }, "choose a subject"));
  box.load = async (subjectId) => {
    if (!subjectId) return clear(box, h("span", { class: "muted" }, "choose a subject"));
    const trials = items(await api(`/trials?subject_id=${subjectId}&limit=1000`));
    const labelled = trials.filter((t) => t.condition);
    clear(
      box,
      labelled.length
        ? labelled.map((t) => h("label", {}, h("input", { type: "checkbox", value: t.id, checked: true }), `#${t.id} ${t.condition} · ${t.filename}`))
        : h("span", { class: "muted" }, "this subject has no trial with a condition label"),
    );
  };
  return box;
}
const pickedTrials = (box) => {
  const all = box.querySelectorAll("input[type=checkbox]");
  const ids = checkedIn(box).map(Number);
  return ids.length === all.length ? undefined : ids;
};

function launchForms(subjects, currentSubject, which) {
  const msg = h("div", { id: "launch-msg" });
  const numberInput = (attrs) => h("input", { type: "number", step: "any", ...attrs });
  const select = (attrs, options) => h("select", attrs, options.map(([v, l]) => h("option", { value: v }, l)));
  const forms = {
    simulate: () => {
      const subj = subjectSelect(subjects, currentSubject, "simulate-subject");
      return {
        subject: subj,
        params: [
          param("models", "models", checks("models", MODEL_NAMES, ["hybrid"]), { legend: true, read: checkedIn }),
          param("conditions", "start postures", checks("conditions", POSTURES, POSTURES), { legend: true, read: checkedIn }),
          param("target", "target", select({}, [["bar", "the bar x = 0.85 L"], ["point", "a point"]])),
          param("end_point", "end point x, y (m)", h("input", { placeholder: "0.55, 0.10", style: { width: "9rem" } }), { hint: "for target = point", read: (el) => (el.value.trim() ? el.value.split(",").map(Number) : undefined) }),
          param("duration", "duration (s)", numberInput({ min: "0.1", placeholder: "Table 2" })),
          param("nodes", "nodes", numberInput({ min: "10", step: "1", placeholder: "default" }), { read: num }),
          param("energy", "|work| in C7", select({}, [["smooth", "tanh smoothing"], ["exact", "exact (slacks)"]])),
        ],
      };
    },
    ioc: () => {
      const subj = subjectSelect(subjects, currentSubject, "ioc-subject");
      const picker = trialPicker("ioc-trials");
      subj.addEventListener("change", () => picker.load(subj.value));
      picker.load(subj.value);
      return {
        subject: subj,
        params: [
          param("trial_ids", "trials to fit (labelled by condition)", picker, { legend: true, read: pickedTrials }),
          param("metric", "metric", select({}, [["phi1", "Φ1 = E_Cart + E_Curv"], ["phi2", "Φ2 GMM likelihood"]])),
          param("method", "method", select({}, [["bilevel", "bi-level (paper)"], ["fast", "fast"]])),
          param("target", "target", select({}, [["bar", "bar"], ["point", "measured end point"]])),
          param("starts", "starts", numberInput({ min: "1", step: "1", value: "1" }), { read: num }),
          param("max_evaluations", "max outer evaluations", numberInput({ min: "1", step: "1", placeholder: "default" }), { read: num }),
          param("nodes", "nodes", numberInput({ min: "10", step: "1", placeholder: "default" }), { read: num }),
          param("costs", "costs in the search", checks("costs", COST_NAMES, COST_NAMES, COST_LABELS), { legend: true, read: (el) => (checkedIn(el).length === COST_NAMES.length ? undefined : checkedIn(el)) }),
        ],
      };
    },
    compare: () => {
      const subj = subjectSelect(subjects, currentSubject, "compare-subject");
      const picker = trialPicker("compare-trials");
      subj.addEventListener("change", () => picker.load(subj.value));
      picker.load(subj.value);
      return {
        subject: subj,
        params: [
          param("models", "models", checks("models", MODEL_NAMES, MODEL_NAMES), { legend: true, read: checkedIn }),
          param("trial_ids", "measured trials", picker, { legend: true, read: pickedTrials }),
          param("target", "target", select({}, [["bar", "the bar (free height)"], ["point", "measured end point"]])),
          param("nodes", "nodes", numberInput({ min: "10", step: "1", placeholder: "default", id: "compare-nodes" }), { hint: "fewer = faster", read: num }),
          param("bar_cost_models", "cost along the bar (Fig. 7) for", checks("bar_cost_models", MODEL_NAMES, []), { legend: true, read: (el) => (checkedIn(el).length ? checkedIn(el) : undefined) }),
          param("bar_step", "bar step (m)", numberInput({ min: "0.005", placeholder: "0.03", id: "compare-bar-step" }), { read: num }),
        ],
      };
    },
    study: () => ({
      subject: null,
      params: [
        param("subject_ids", "subjects (none ticked: every subject)", checks("subject_ids", subjects.map((x) => String(x.id)), [], Object.fromEntries(subjects.map((x) => [String(x.id), x.name]))), { legend: true, read: (el) => (checkedIn(el).length ? checkedIn(el).map(Number) : undefined) }),
        param("ioc_method", "IOC method", select({}, [["fast", "fast"], ["bilevel", "bi-level (paper)"]])),
        param("metric", "metric", select({}, [["phi1", "Φ1"], ["phi2", "Φ2"]])),
        param("target", "target", select({}, [["bar", "bar"], ["point", "measured end point"]])),
        param("max_evaluations", "max IOC evaluations", numberInput({ min: "1", step: "1", placeholder: "default" }), { read: num }),
        param("models", "models compared", checks("models", MODEL_NAMES, MODEL_NAMES), { legend: true, read: (el) => (checkedIn(el).length === MODEL_NAMES.length ? undefined : checkedIn(el)) }),
      ],
    }),
  };
  const body = h("div");
  const submit = h("button", { class: "primary", id: "launch-button", type: "button" }, "Launch");
  let current = forms[which] ? which : "compare";
  let form;
  const tabBar = h("div", { class: "tabs" });
  async function show(kind) {
    current = kind;
    form = forms[kind]();
    const accepted = (await paramSchemas())[kind];
    form.params = form.params.filter((p) => !accepted || accepted.has(p.dataset.param));
    clear(tabBar, Object.keys(forms).map((k) => h("a", { href: "javascript:void 0", class: k === kind ? "active" : "", id: `launch-tab-${k}`, onclick: (e) => { e.preventDefault(); show(k); } }, k)));
    const inline = form.params.filter((p) => p.tagName === "LABEL");
    const blocks = form.params.filter((p) => p.tagName !== "LABEL");
    clear(
      body,
      h("form", { id: `form-${kind}`, onsubmit: (e) => e.preventDefault() }, h("div", { class: "row" }, form.subject ? field("subject", form.subject) : null, inline), blocks),
    );
    clear(msg);
  }
  submit.addEventListener("click", async () => {
    const params = {};
    for (const p of form.params) {
      const v = p.read();
      if (v !== undefined && !(typeof v === "number" && Number.isNaN(v))) params[p.dataset.param] = v;
    }
    const payload = { kind: current, params };
    if (form.subject && form.subject.value) payload.subject_id = Number(form.subject.value);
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
      h("div", { class: "row head-row" }, h("h1", {}, `Job ${job.id} · ${job.kind}`), statusBadge(job.status), h("span", { class: "spacer" }), ACTIVE.has(job.status) ? h("button", { class: "danger", id: "cancel-job", onclick: () => cancelJob(id, tick) }, "Cancel") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result.csv`, download: `job_${id}.csv` }, "Result CSV") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result`, target: "_blank" }, "Result JSON") : null),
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
    if (!ACTIVE.has(job.status) && !rendered) {
      rendered = true;
      clear(body, h("p", { class: "muted" }, "Loading the result…"));
      try {
        const result = await api(`/jobs/${id}/result`);
        if (!alive()) return true;
        clear(body);
        if (job.status !== "succeeded") {
          // a failed or cancelled job may still have finished some parts: show those
          if (!result.items?.length) return true;
          body.append(h("div", { class: "notice" }, `The job ${job.status}: the results of the ${result.items.length} part(s) that finished.`));
        }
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
