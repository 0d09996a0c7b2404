// Jobs: the live list (auto-refresh, progress, cancel), the launch forms, and one job's page
// (live progress, then its result drawn by kind).
import { api, items } from "../api.js";
import { href, setQuery } from "../router.js";
import {
  clear,
  errorBox,
  field,
  figure,
  fmt,
  fmtTime,
  h,
  progressBar,
  table,
} from "../ui.js";
import { conventions } from "../conventions.js";
import { renderDesign } from "./design.js";
import { renderCompare, renderIoc, renderSimulate } from "./results.js";
import { renderStudy } from "./study.js";

const ACTIVE = new Set(["queued", "running"]);

// One status a person can read: what ran, and whether what it computed is an optimum. A job
// that ran to the end but whose science did not converge (an IOC at its evaluation cap,
// predictions that did not converge) is never shown as plain success, nor as two badges.
export function jobStatus(job) {
  if (job.status === "succeeded" && job.outcome === "not_converged") {
    return h("span", { class: "badge o-not-converged", "data-status": job.status, title: job.outcome_detail || "" }, "ran to the end · not converged");
  }
  return h("span", { class: `badge s-${job.status}`, "data-status": job.status }, job.status);
}

// ids as runs: "#1–#40 #45 #47–#49"
function idRanges(ids) {
  const sorted = [...ids].sort((a, b) => a - b);
  const runs = [];
  for (const i of sorted) {
    const last = runs.at(-1);
    if (last && i === last[1] + 1) last[1] = i;
    else runs.push([i, i]);
  }
  return runs.map(([a, b]) => (a === b ? `#${a}` : `#${a}–#${b}`)).join(" ");
}

// The job's parameters as a small definition list (a long list wraps inside its cell, never
// widens the page); trials as their ids, subjects by name.
function paramsList(params, names) {
  const value = (k, v) => {
    if (k === "subject_ids" && Array.isArray(v)) return v.map((i) => names.get(String(i)) ?? `#${i}`).join(", ");
    if (k === "trial_ids" && Array.isArray(v)) return `${v.length}: ${idRanges(v)}`;
    if (Array.isArray(v)) return v.map((x) => (typeof x === "object" && x !== null ? JSON.stringify(x) : String(x).replaceAll("_", " "))).join(", ");
    if (v !== null && typeof v === "object") return Object.entries(v).map(([a, b]) => `${a.replaceAll("_", " ")} ${typeof b === "object" ? JSON.stringify(b) : b}`).join(", ");
    return typeof v === "string" ? v.replaceAll("_", " ") : String(v);
  };
  const entries = Object.entries(params || {});
  if (!entries.length) return h("span", { class: "muted" }, "the defaults");
  return h("dl", { class: "kv params", id: "job-params" }, entries.map(([k, v]) => [h("dt", {}, k.replaceAll("_", " ")), h("dd", { "data-param": k }, value(k, v))]));
}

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

const JOB_PAGE = 50; // jobs per page of the list (it is asked for again every 2 s)

export async function jobsView(ctx) {
  const { main, query, onLeave, alive } = ctx;
  const state = { status: query.status || "", kind: query.kind || "", subject_id: query.subject_id || "", offset: Number(query.offset || 0) };
  const pagePath = () => {
    const qs = new URLSearchParams({ limit: JOB_PAGE, offset: state.offset });
    for (const k of ["status", "kind", "subject_id"]) if (state[k]) qs.set(k, state[k]);
    return `/jobs?${qs}`;
  };
  // the first page is asked for beside the subjects, not after them
  let firstPage = api(pagePath());
  firstPage.catch(() => {}); // (its error is shown by load())
  const subjects = items(await api("/subjects?limit=500"));
  const names = new Map(subjects.map((s) => [String(s.id), s.name]));
  const opt = (vals, cur, all) => [h("option", { value: "" }, all), vals.map((v) => h("option", { value: v, selected: v === cur }, v))];
  const statusSel = h("select", { id: "job-status-filter" }, opt(["queued", "running", "succeeded", "failed", "cancelled"], state.status, "any status"));
  const kindSel = h("select", { id: "job-kind-filter" }, opt(["simulate", "ioc", "compare", "study", "design"], state.kind, "any kind"));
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
    setQuery({ ...state, offset: state.offset || "" });
    let page;
    try {
      page = await (firstPage || api(pagePath()));
    } catch (err) {
      clear(holder, errorBox(err));
      return;
    } finally {
      firstPage = null;
    }
    if (!alive()) return;
    let jobs = items(page);
    const total = typeof page?.total === "number" ? page.total : jobs.length;
    if (state.subject_id) jobs = jobs.filter((j) => String(j.subject_id) === state.subject_id);
    jobs.sort((a, b) => b.id - a.id);
    const move = (offset) => () => {
      state.offset = Math.max(0, offset);
      load();
    };
    const pager = h(
      "div",
      { class: "row", style: { marginTop: "0.5rem" } },
      h("button", { class: "small", id: "jobs-newer", disabled: state.offset <= 0, onclick: move(state.offset - JOB_PAGE) }, "← newer"),
      h("span", { class: "muted" }, total ? `${state.offset + 1}–${state.offset + jobs.length} of ${total}` : "0 jobs"),
      h("button", { class: "small", id: "jobs-older", disabled: state.offset + jobs.length >= total, onclick: move(state.offset + JOB_PAGE) }, "older →"),
    );
    clear(
      holder,
      table(
        [
          { key: "id", label: "id", num: true, fmt: (v) => h("a", { href: href(`/jobs/${v}`) }, v) },
          { key: "kind", label: "kind" },
          { key: (j) => names.get(String(j.subject_id)) ?? j.subject_id, label: "subject" },
          {
            key: "status",
            label: "status",
            fmt: (v, j) => jobStatus(j),
            csv: (j) => (j.outcome === "not_converged" ? `${j.status} (not converged)` : j.status),
          },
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
        { csvName: "jobs", caption: `${total} jobs${total > jobs.length ? `, the ${state.offset ? "" : "newest "}${jobs.length} on this page` : ""}`, empty: "No job yet: launch one below." },
      ),
      pager,
    );
    stamp.textContent = `updated ${new Date().toLocaleTimeString(undefined, { hour12: false })}`;
  }
  statusSel.addEventListener("change", () => { state.status = statusSel.value; state.offset = 0; load(); });
  kindSel.addEventListener("change", () => { state.kind = kindSel.value; state.offset = 0; load(); });
  subjSel.addEventListener("change", () => { state.subject_id = subjSel.value; state.offset = 0; load(); });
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
// Built from the API's own contract: POST /jobs takes one request model per kind (a oneOf told
// apart by `kind`), each with its *Params schema in /openapi.json: names, types, defaults, enums,
// bounds and descriptions. Each input carries the name of the job parameter it sets; a
// parameter left empty is not sent, so the server's default applies.

let contract = null;
// kind -> its params schema, in the schema's order; fetched once per page load.
function jobParamSchemas() {
  if (!contract) {
    contract = api("/openapi.json").then((doc) => {
      const all = doc?.components?.schemas || {};
      const deref = (s) => (s?.$ref ? all[s.$ref.split("/").pop()] : s);
      const body = doc?.paths?.["/jobs"]?.post?.requestBody?.content?.["application/json"]?.schema;
      const kinds = Object.entries(body?.discriminator?.mapping || {});
      if (!kinds.length) throw new Error("this server's /openapi.json does not describe the job kinds");
      return Object.fromEntries(kinds.map(([kind, ref]) => [kind, deref(deref({ $ref: ref })?.properties?.params) || { properties: {} }]));
    });
    contract.catch(() => { contract = null; }); // a failed fetch is tried again next time
  }
  return contract;
}

// One property of a params schema, with `X | None` (anyOf X, null) unwrapped.
function propSpec(name, prop) {
  const alts = (prop.anyOf || []).filter((s) => s.type !== "null");
  return { ...(alts.length === 1 ? alts[0] : prop), name, default: prop.default ?? null, description: prop.description || "" };
}

const checkedIn = (el) => [...el.querySelectorAll("input[type=checkbox]:checked")].map((i) => i.value);
const num = (el) => (el.value === "" ? undefined : Number(el.value));
const text = (el) => (el.value === "" ? undefined : el.value);
const numbers = (el) => (el.value.trim() ? el.value.split(",").map(Number) : undefined);
// a mapping typed as JSON; text that is not JSON is sent as it is, for the API to name the fault
const jsonValue = (el) => {
  if (!el.value.trim()) return undefined;
  try {
    return JSON.parse(el.value);
  } catch {
    return el.value;
  }
};
const words = (name) => name.replaceAll("_", " ");
// the paper numbers the costs C1..C8 in the order the schema lists them
const optionText = (name, value, i) => (name === "costs" ? `C${i + 1} ${words(value)}` : words(value));

// A labelled input bound to job parameter `spec.name`; `read` turns the input into the value sent.
function param(spec, input, { read = text, legend = false, label = words(spec.name) } = {}) {
  const hint = spec.description ? h("small", { class: "muted" }, spec.description) : null;
  const wrap = legend
    ? h("fieldset", { "data-param": spec.name }, h("legend", {}, label), input, hint)
    : h("label", { class: "field", "data-param": spec.name }, h("span", {}, label), input, hint);
  wrap.read = () => read(input);
  return wrap;
}

// Ticks for a list of names. A list whose default is null leaves the choice to the server
// (its description says what it picks): nothing ticked sends nothing.
function checks(spec, id, values, labels = values.map((v, i) => optionText(spec.name, v, i))) {
  const ticked = spec.default || [];
  const box = h(
    "div",
    { class: "checks", id },
    values.map((v, i) => h("label", {}, h("input", { type: "checkbox", name: spec.name, value: v, checked: ticked.includes(v) }), labels[i])),
  );
  const read = (el) => (spec.default === null && !checkedIn(el).length ? undefined : checkedIn(el));
  return param(spec, box, { legend: true, read, label: spec.default === null ? `${words(spec.name)} (none ticked: the default)` : words(spec.name) });
}

function subjectSelect(subjects, current, id) {
  return h(
    "select",
    { name: "subject_id", id },
    h("option", { value: "" }, "choose…"),
    subjects.map((s) => h("option", { value: s.id, selected: String(s.id) === String(current) }, `${s.name} (#${s.id})`)),
  );
}

// The subject's trials as checkboxes, each with the condition the job puts it in (its label, else
// its start-posture group); all ticked means "the API's default" (every trial).
function trialPicker(id, subj) {
  const box = h("div", { class: "checks", id }, h("span", { class: "muted" }, "choose a subject"));
  box.load = async (subjectId) => {
    if (!subjectId) return clear(box, h("span", { class: "muted" }, "choose a subject"));
    const trials = items(await api(`/trials?subject_id=${subjectId}&limit=1000`));
    const usable = trials.filter((t) => t.condition_used ?? t.condition);
    const label = (t) => (t.condition ? t.condition : `${t.condition_used} (start-posture group)`);
    clear(
      box,
      usable.length
        ? usable.map((t) => h("label", {}, h("input", { type: "checkbox", value: t.id, checked: true }), `#${t.id} ${label(t)} · ${t.filename}`))
        : h("span", { class: "muted" }, "this subject has no trial"),
    );
  };
  subj?.addEventListener("change", () => box.load(subj.value));
  box.load(subj?.value);
  return box;
}
const pickedTrials = (box) => {
  const all = box.querySelectorAll("input[type=checkbox]");
  const ids = checkedIn(box).map(Number);
  return ids.length === all.length ? undefined : ids;
};

// A yes/no parameter (profile, cross_validate) as a checkbox: sends true or false.
function flag(spec, id) {
  const box = h("input", { type: "checkbox", id, checked: spec.default === true });
  return param(spec, box, { read: (el) => el.checked });
}

// The input for one parameter, chosen by its schema; the id lists get pickers of the records.
function paramInput(spec, { kind, subjects, subj }) {
  const id = `${kind}-${spec.name.replaceAll("_", "-")}`;
  if (spec.name === "trial_ids") return param(spec, trialPicker(id, subj), { legend: true, read: pickedTrials });
  if (spec.name === "subject_ids") {
    const box = checks({ ...spec, default: null }, id, subjects.map((x) => String(x.id)), subjects.map((x) => x.name));
    const read = box.read;
    box.read = () => read()?.map(Number);
    return box;
  }
  if (spec.type === "array" && spec.items?.enum) return checks(spec, id, spec.items.enum);
  if (spec.enum) {
    // a null default leaves the choice to the server (its description says how): an empty option
    const empty = spec.default === null ? h("option", { value: "" }, "default (see below)") : null;
    const select = h("select", { id }, empty, spec.enum.map((v) => h("option", { value: v, selected: v === spec.default }, v)));
    return param(spec, select);
  }
  if (spec.type === "boolean") return flag(spec, id);
  const shown = spec.default === null ? "default" : String(spec.default);
  if (spec.type === "integer" || spec.type === "number") {
    const input = h("input", {
      type: "number",
      id,
      step: spec.type === "integer" ? "1" : "any",
      min: spec.minimum ?? spec.exclusiveMinimum,
      max: spec.maximum ?? spec.exclusiveMaximum,
      placeholder: shown,
    });
    return param(spec, input, { read: num });
  }
  if (spec.type === "array") {
    // a point or a list of numbers, typed "a, b"
    const n = spec.prefixItems?.length;
    const input = h("input", { id, placeholder: n === 2 ? "x, y" : "comma-separated", style: { width: "9rem" } });
    return param(spec, input, { read: numbers });
  }
  if (spec.type === "object") {
    // a mapping (a design's rivals) as JSON; left empty, the server's default
    const input = h("textarea", { id, rows: 3, cols: 60, placeholder: '{"name": "hybrid", "other": {"angle_jerk": 0.0015, "energy": 1}}' });
    return param(spec, input, { legend: true, read: jsonValue });
  }
  return param(spec, h("input", { id, placeholder: shown, maxlength: spec.maxLength }));
}

function launchForms(subjects, currentSubject, which) {
  const msg = h("div", { id: "launch-msg" });
  const body = h("div");
  const submit = h("button", { class: "primary", id: "launch-button", type: "button", disabled: true }, "Launch");
  const tabBar = h("div", { class: "tabs" });
  let current;
  let form;
  async function show(kind) {
    let schemas;
    try {
      schemas = await jobParamSchemas();
    } catch (err) {
      clear(body, errorBox(err));
      return;
    }
    current = schemas[kind] ? kind : "compare" in schemas ? "compare" : Object.keys(schemas)[0];
    const props = schemas[current].properties || {};
    // a study names its subjects in its params; the other kinds run for one subject
    const subj = props.subject_ids ? null : subjectSelect(subjects, currentSubject, `${current}-subject`);
    const params = Object.entries(props).map(([name, prop]) => paramInput(propSpec(name, prop), { kind: current, subjects, subj }));
    form = { subject: subj, params };
    clear(tabBar, Object.keys(schemas).map((k) => h("a", { href: "#", class: k === current ? "active" : "", id: `launch-tab-${k}`, onclick: (e) => { e.preventDefault(); show(k); } }, k)));
    const inline = params.filter((p) => p.tagName === "LABEL");
    const blocks = params.filter((p) => p.tagName !== "LABEL");
    clear(
      body,
      h("form", { id: `form-${current}`, onsubmit: (e) => e.preventDefault() }, h("div", { class: "row" }, subj ? field("subject", subj) : null, inline), blocks),
    );
    clear(msg);
    submit.disabled = false;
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
  show(which);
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
  // The result is asked for beside the job (most jobs opened have finished); kept only if the
  // job had finished when its status came back.
  let early = api(`/jobs/${id}/result`);
  early.catch(() => {});
  conventions().catch(() => {}); // (the renderers wait for it; a failure is shown by them)
  // subjects by name (the job and its parameters name them by id)
  const subjectNames = api("/subjects?limit=500").then((p) => new Map(items(p).map((s) => [String(s.id), s.name])), () => new Map());

  async function tick() {
    let job;
    try {
      job = await api(`/jobs/${id}`);
    } catch (err) {
      clear(head, errorBox(err));
      return true;
    }
    const names = await subjectNames;
    if (!alive()) return true;
    const p = job.progress || {};
    if (p.iteration != null && p.phi != null) phiSeen.set(p.iteration, p.phi);
    const f = jobProgress(job);
    clear(
      head,
      h("div", { class: "row head-row" }, h("h1", {}, `Job ${job.id} · ${job.kind}`), jobStatus(job), h("span", { class: "spacer" }), ACTIVE.has(job.status) ? h("button", { class: "danger", id: "cancel-job", onclick: () => cancelJob(id, tick) }, "Cancel") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result.csv`, download: `job_${id}.csv` }, "Result CSV") : null, job.status === "succeeded" ? h("a", { class: "button", href: `/jobs/${id}/result`, target: "_blank" }, "Result JSON") : null),
      h(
        "section",
        { class: "card" },
        h("div", { class: "progress big", id: "job-progress", "data-fraction": f }, h("div", { class: "bar", style: { width: `${(100 * f).toFixed(1)}%` } }), h("span", { class: "pct" }, `${Math.round(100 * f)} %`)),
        h("p", { class: "muted", id: "job-progress-text" }, progressText(p) || (job.parts_total ? `${job.parts_done} of ${job.parts_total} parts` : "")),
        h(
          "dl",
          { class: "kv" },
          h("dt", {}, "subject"), h("dd", { id: "job-subject" }, job.subject_id != null ? h("a", { href: href("/trials", { subject_id: job.subject_id }) }, names.get(String(job.subject_id)) ?? `#${job.subject_id}`) : "–"),
          h("dt", {}, "parameters"), h("dd", {}, paramsList(job.params, names)),
          h("dt", {}, "created / started / finished"), h("dd", {}, `${fmtTime(job.created_at)} / ${fmtTime(job.started_at)} / ${fmtTime(job.finished_at)}`),
          h("dt", {}, "attempts · worker"), h("dd", {}, `${fmt(job.attempts)} · ${job.worker || "–"}`),
        ),
        job.error ? errorBox(job.error) : null,
        job.outcome === "not_converged"
          ? h("div", { class: "notice warn", id: "job-outcome" }, h("strong", {}, "Not an optimum. "), h("span", { class: "pre" }, job.outcome_detail || ""), job.kind === "ioc" ? " The weights below are the best the search saw." : "")
          : null,
      ),
    );
    if (job.status === "running" && job.kind === "ioc" && phiSeen.size && !rendered) {
      // Φ as it comes in, before the result exists
      clear(body);
      const xs = [...phiSeen.keys()].sort((a, b) => a - b);
      figure(body, { id: "fig-phi-live", title: "Φ per outer iteration (live)", traces: [{ x: xs, y: xs.map((k) => phiSeen.get(k)), mode: "lines+markers", name: "Φ" }], layout: { xaxis: { title: { text: "outer iteration" } }, yaxis: { title: { text: "Φ" } } }, height: 300 });
    }
    if (ACTIVE.has(job.status)) early = null; // asked for before the job finished
    if (!ACTIVE.has(job.status) && !rendered) {
      rendered = true;
      clear(body, h("p", { class: "muted" }, "Loading the result…"));
      try {
        let result = await (early || api(`/jobs/${id}/result`));
        // read while the last parts were still being stored: read again, whole
        if (early && !result.complete) result = await api(`/jobs/${id}/result`);
        early = null;
        if (!alive()) return true;
        clear(body);
        if (job.status !== "succeeded") {
          // a failed or cancelled job may still have finished some parts: show those
          if (!result.items?.length) return true;
          body.append(h("div", { class: "notice" }, `The job ${job.status}: the results of the ${result.items.length} part(s) that finished.`));
        }
        const render = { simulate: renderSimulate, ioc: renderIoc, compare: renderCompare, study: renderStudy, design: renderDesign }[job.kind];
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
