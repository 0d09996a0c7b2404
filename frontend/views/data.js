// Subjects, trials (table, filters, upload, delete) and the single-trial view.
import { api, items } from "../api.js";
import { href, setQuery } from "../router.js";
import { clear, COLORS, errorBox, field, figure, fmt, fmtTime, h, table } from "../ui.js";

const BAR_FRACTION = 0.85; // science.md §4: the bar stands at x = 0.85 L
const SUBJECT_PAGE = 500; // subjects listed at once (the search filters them in the page)
const fixed = (digits) => (v) => (v == null || v === "" ? "–" : Number(v).toFixed(digits));
const UP_AXES = ["x", "y", "z", "-x", "-y", "-z"]; // TrialOut.up in /openapi.json

export const FEATURE_COLUMNS = [
  ["md", "MD (s)", "movement duration"],
  ["pv", "PV (m/s)", "peak tangential velocity"],
  ["tpv", "TPV", "relative time to peak velocity"],
  ["vpeak_vmean", "Vpeak/Vmean", "peak over mean velocity"],
  ["cd", "CD (m)", "curvilinear distance"],
  ["rp", "RP (/L)", "reached point: end height / arm length"],
  ["mv_deg", "MV (°)", "movement-vector angle"],
  ["sipc", "sIPC", "signed index of path curvature (positive: concave)"],
  ["joint_coupling_r2", "r²", "shoulder–elbow joint coupling"],
];

// A subject's attributes (free-form metadata; generating_mix: a synthetic subject's true
// cost mix) as "key: value" items, objects as compact JSON.
export function attributesText(attributes) {
  const entries = Object.entries(attributes || {});
  if (!entries.length) return "–";
  return h(
    "span",
    { class: "attributes" },
    entries.map(([k, v], i) => [i ? " · " : "", h("b", {}, k), `: ${compact(v)}`]),
  );
}

// A stored value to read, numbers to three significant digits (a generating mix's weights are
// stored as 0.30000000000000004): {weights: {energy: 1, angle_acceleration: 0.1}}
function compact(v) {
  if (typeof v === "number") return Number.isFinite(v) ? String(Number(v.toPrecision(3))) : String(v);
  if (Array.isArray(v)) return `[${v.map(compact).join(", ")}]`;
  if (v !== null && typeof v === "object") return `{${Object.entries(v).map(([k, x]) => `${k}: ${compact(x)}`).join(", ")}}`;
  return fmt(v);
}

// The attributes field's text as an object, or an error message (checked before anything is sent).
function parseAttributes(text) {
  let value;
  try {
    value = JSON.parse(text);
  } catch (err) {
    return { error: `Attributes are not valid JSON: ${err.message}` };
  }
  if (value === null || typeof value !== "object" || Array.isArray(value)) {
    return { error: 'Attributes must be a JSON object, e.g. {"age_years": 24, "sex": "F"}' };
  }
  return { value };
}

export async function subjectMap() {
  const subs = items(await api("/subjects"));
  return new Map(subs.map((s) => [String(s.id), s]));
}

// ---------------- subjects ----------------

export async function subjectsView(ctx) {
  const { main, query, alive } = ctx;
  const page = await api(`/subjects?limit=${SUBJECT_PAGE}`);
  const subjects = items(page);
  let total = page.total ?? subjects.length; // kept in step with creations and deletions
  // Trials per subject from each list's total (one tiny request per subject, not every trial),
  // asked for once the table is on the screen: each count fills its cell when it comes.
  const trialCounts = new Map();
  async function countTrials() {
    for (const s of subjects) {
      if (!alive()) return;
      try {
        const n = (await api(`/trials?subject_id=${s.id}&limit=1`)).total;
        trialCounts.set(String(s.id), n);
        for (const cell of main.querySelectorAll(`[data-trials-of="${s.id}"]`)) cell.textContent = String(n);
      } catch {
        trialCounts.set(String(s.id), null);
      }
    }
  }
  const search = h("input", { type: "search", placeholder: "Search name, notes or attributes", value: query.q || "", id: "subject-search", style: { width: "18rem" } });
  const holder = h("div");
  const msg = h("div", { id: "subject-msg" });

  function draw() {
    const q = search.value.trim().toLowerCase();
    setQuery(q ? { q } : {});
    const rows = subjects.filter(
      (s) => !q || `${s.name} ${s.notes || ""} ${JSON.stringify(s.attributes || {})}`.toLowerCase().includes(q) || String(s.id) === q,
    );
    clear(
      holder,
      table(
        [
          { key: "id", label: "id", num: true },
          { key: "name", label: "name", fmt: (v, r) => h("a", { href: href("/trials", { subject_id: r.id }) }, v) },
          // one number of decimals per column, whether the value is whole or not (70.0, 70.8)
          { key: "mass", label: "mass (kg)", num: true, fmt: fixed(1) },
          { key: "height", label: "height (m)", num: true, fmt: fixed(2) },
          { key: "upper_arm_length", label: "upper arm (m)", num: true, fmt: fixed(3) },
          { key: "forearm_hand_length", label: "forearm+hand (m)", num: true, fmt: fixed(3) },
          {
            key: (r) => trialCounts.get(String(r.id)),
            label: "trials",
            num: true,
            fmt: (v, r) => h("span", { "data-trials-of": r.id }, trialCounts.has(String(r.id)) ? fmt(v) : "…"),
          },
          { key: "notes", label: "notes", wrap: true },
          { key: "attributes", label: "attributes", wrap: true, fmt: attributesText, csv: (r) => JSON.stringify(r.attributes || {}) },
          {
            key: "id",
            label: "",
            csv: false,
            fmt: (v, r) =>
              h(
                "span",
                { class: "row nowrap" },
                h("a", { href: href("/trials", { subject_id: v }) }, "trials"),
                h("a", { href: href("/jobs", { subject_id: v }) }, "jobs"),
                h(
                  "button",
                  {
                    class: "small danger",
                    onclick: async () => {
                      if (!confirm(`Delete subject ${r.name} with its trials, its jobs and the study jobs that include it?`)) return;
                      try {
                        await api(`/subjects/${v}`, { method: "DELETE" });
                        subjects.splice(subjects.indexOf(r), 1);
                        total -= 1;
                        draw();
                      } catch (err) {
                        clear(msg, errorBox(err));
                      }
                    },
                  },
                  "delete",
                ),
              ),
          },
        ],
        rows,
        {
          csvName: "subjects",
          caption: `${rows.length} of ${total} subjects${total > subjects.length ? ` (the first ${subjects.length} listed)` : ""}`,
          empty: "No subject yet: create one below.",
        },
      ),
    );
  }
  search.addEventListener("input", draw);

  const form = h(
    "form",
    { class: "row", id: "subject-form" },
    field("name", h("input", { name: "name", required: true, placeholder: "S01" })),
    field("mass (kg)", h("input", { name: "mass", type: "number", step: "any", min: "1", required: true, placeholder: "e.g. 70" }), "required"),
    field("height (m)", h("input", { name: "height", type: "number", step: "any", min: "0.5", required: true, placeholder: "e.g. 1.76" }), "required"),
    field("upper arm (m)", h("input", { name: "upper_arm_length", type: "number", step: "any", min: "0" }), "optional, measured"),
    field("forearm+hand (m)", h("input", { name: "forearm_hand_length", type: "number", step: "any", min: "0" }), "optional, measured"),
    field("left upper arm (m)", h("input", { name: "left_upper_arm_length", type: "number", step: "any", min: "0" }), "optional: if the left arm differs"),
    field("left forearm+hand (m)", h("input", { name: "left_forearm_hand_length", type: "number", step: "any", min: "0" }), "optional: a left-arm reach uses these"),
    field("notes", h("input", { name: "notes" })),
    field(
      "attributes (JSON)",
      h("textarea", { name: "attributes", id: "subject-attributes", rows: 2, placeholder: '{"age_years": 24, "sex": "F", "handedness": "right", "group": "control"}' }),
      "optional: age, sex, handedness, group, …",
    ),
    h("button", { class: "primary", type: "submit" }, "Create subject"),
  );
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const fd = new FormData(form);
    const body = {};
    for (const [k, v] of fd.entries()) {
      if (v === "" || (k === "attributes" && !v.trim())) continue;
      if (k === "attributes") {
        const parsed = parseAttributes(v);
        if (parsed.error) return clear(msg, errorBox(parsed.error));
        body[k] = parsed.value;
      } else {
        body[k] = ["mass", "height", "upper_arm_length", "forearm_hand_length", "left_upper_arm_length", "left_forearm_hand_length"].includes(k) ? Number(v) : v;
      }
    }
    try {
      const created = await api("/subjects", { method: "POST", json: body });
      subjects.push(created);
      total += 1;
      trialCounts.set(String(created.id), 0); // a new subject has no trial yet
      form.reset();
      clear(msg, h("div", { class: "notice" }, `Created subject ${created.name} (id ${created.id}). `, h("a", { href: href("/trials", { subject_id: created.id }) }, "Upload its trials →")));
      draw();
    } catch (err) {
      clear(msg, errorBox(err));
    }
  });

  clear(
    main,
    h("h1", {}, "Subjects"),
    h("section", { class: "card" }, h("div", { class: "row" }, search), h("div", { style: { marginTop: "0.6rem" } }, holder)),
    h("section", { class: "card" }, h("h2", {}, "New subject"), form, msg),
  );
  draw();
  countTrials();
}

// ---------------- trials ----------------

export async function trialsView(ctx) {
  const { main, query } = ctx;
  const pageSize = 50;
  const state = {
    subject_id: query.subject_id || "",
    condition: query.condition || "",
    q: query.q || "",
    offset: Number(query.offset || 0),
  };
  const pagePath = () => {
    const qs = new URLSearchParams({ limit: pageSize, offset: state.offset });
    if (state.subject_id) qs.set("subject_id", state.subject_id);
    if (state.condition) qs.set("condition", state.condition);
    return `/trials?${qs}`;
  };
  // the first page is asked for beside the subjects, not after them
  let firstPage = api(pagePath());
  firstPage.catch(() => {}); // (its error is shown by load())
  const subjects = items(await api(`/subjects?limit=${SUBJECT_PAGE}`));
  const byId = new Map(subjects.map((s) => [String(s.id), s]));

  const subjectSel = h(
    "select",
    { id: "trial-subject-filter" },
    h("option", { value: "" }, "all subjects"),
    subjects.map((s) => h("option", { value: s.id, selected: String(s.id) === state.subject_id }, `${s.name} (#${s.id})`)),
  );
  const condInput = h("input", { type: "search", placeholder: "condition (e.g. P1)", value: state.condition, id: "trial-condition-filter", list: "known-conditions" });
  const knownConditions = h("datalist", { id: "known-conditions" });
  const search = h("input", { type: "search", placeholder: "search file name", value: state.q, id: "trial-search" });
  const holder = h("div");
  const msg = h("div");

  async function load() {
    setQuery({ ...state, offset: state.offset || "" });
    let data;
    try {
      data = await (firstPage || api(pagePath()));
    } catch (err) {
      firstPage = null;
      clear(holder, errorBox(err));
      return;
    }
    firstPage = null;
    const all = items(data);
    const total = data && typeof data.total === "number" ? data.total : all.length;
    const seen = new Set([...knownConditions.children].map((o) => o.value));
    for (const c of new Set(all.map((t) => t.condition).filter(Boolean))) {
      if (!seen.has(c)) knownConditions.append(h("option", { value: c }));
    }
    const q = state.q.toLowerCase();
    const rows = all.filter((t) => !q || `${t.filename || t.file_name || ""} ${t.condition || ""}`.toLowerCase().includes(q));
    const feat = (k) => (r) => (r.features || {})[k];
    const cols = [
      { key: "id", label: "id", num: true, fmt: (v) => h("a", { href: href(`/trials/${v}`) }, v) },
      { key: (r) => byId.get(String(r.subject_id))?.name ?? r.subject_id, label: "subject" },
      { key: "condition", label: "label" },
      // the condition jobs use: the label, else the start-posture group (computed on upload)
      {
        key: (r) => r.condition_used ?? r.condition,
        label: "condition",
        title: "the label, else the start-posture group (P1–P5 within 15°, else S1, S2, …)",
        fmt: (v, r) => (r.condition || v == null ? fmt(v) : h("span", { class: "posture-group", title: "start-posture group" }, `${v} (posture)`)),
      },
      { key: (r) => r.filename || r.file_name || r.name, label: "file" },
      { key: "fmt", label: "format", fmt: (v, r) => fmt(v ?? r.format) },
      ...FEATURE_COLUMNS.map(([k, label, title]) => ({ key: feat(k), label, title, num: true })),
      { key: "created_at", label: "uploaded", fmt: fmtTime },
      {
        key: "id",
        label: "",
        csv: false,
        fmt: (v) =>
          h(
            "span",
            { class: "row nowrap" },
            h("a", { href: href(`/trials/${v}`) }, "view"),
            h(
              "button",
              {
                class: "small danger",
                onclick: async () => {
                  if (!confirm(`Delete trial ${v}?`)) return;
                  try {
                    await api(`/trials/${v}`, { method: "DELETE" });
                    load();
                  } catch (err) {
                    clear(msg, errorBox(err));
                  }
                },
              },
              "delete",
            ),
          ),
      },
    ];
    const pager = h(
      "div",
      { class: "row", style: { marginTop: "0.5rem" } },
      h("button", { class: "small", disabled: state.offset <= 0, onclick: () => { state.offset = Math.max(0, state.offset - pageSize); load(); } }, "← previous"),
      h("span", { class: "muted" }, total ? `${state.offset + 1}–${Math.min(total, state.offset + all.length)} of ${total}` : "0 trials"),
      h("button", { class: "small", disabled: state.offset + all.length >= total, onclick: () => { state.offset += pageSize; load(); } }, "next →"),
    );
    clear(holder, table(cols, rows, { csvName: "trials", caption: `${total} trials${q ? `, ${rows.length} match “${state.q}” on this page` : ""}`, empty: "No trial matches." }), pager);
  }
  subjectSel.addEventListener("change", () => { state.subject_id = subjectSel.value; state.offset = 0; load(); uploadSubject.value = subjectSel.value; });
  condInput.addEventListener("change", () => { state.condition = condInput.value.trim(); state.offset = 0; load(); });
  search.addEventListener("input", () => { state.q = search.value.trim(); load(); });

  // ---- upload ----
  const uploadSubject = h(
    "select",
    { name: "subject_id", id: "upload-subject", required: true },
    h("option", { value: "" }, "choose…"),
    subjects.map((s) => h("option", { value: s.id, selected: String(s.id) === state.subject_id }, `${s.name} (#${s.id})`)),
  );
  const fileInput = h("input", { type: "file", multiple: true, id: "upload-files", accept: ".c3d,.csv,.trc,.txt", style: { display: "none" } });
  const staticInput = h("input", { type: "file", id: "upload-static", accept: ".c3d,.csv,.trc,.txt" });
  const condUpload = h("input", { name: "condition", id: "upload-condition", placeholder: "P1 … P5 or a label", list: "posture-list" });
  const barInput = h("input", { name: "bar_distance", id: "upload-bar", type: "number", step: "any", min: "0", placeholder: "0.85 L" });
  // the task decides what a job fits the movements to: never a bar the subject did not have
  const taskSel = h(
    "select",
    { name: "task", id: "upload-task", required: true, title: "what the subject reached for" },
    h("option", { value: "" }, "choose…"),
    h("option", { value: "bar" }, "a vertical bar (at the bar distance)"),
    h("option", { value: "point" }, "point targets (no bar)"),
  );
  taskSel.addEventListener("change", () => {
    barInput.disabled = taskSel.value === "point";
    if (barInput.disabled) barInput.value = "";
  });
  // How to read the files (the trial row keeps them; PATCH /trials/{id} reads them again).
  const upSel = h(
    "select",
    { name: "up", id: "upload-up", title: "the lab's vertical axis" },
    h("option", { value: "" }, "the format's (TRC: Y, others: Z)"),
    UP_AXES.map((a) => h("option", { value: a }, a.replace("-", "−"))),
  );
  const armSel = h(
    "select",
    { name: "arm", id: "upload-arm", title: "the arm analysed" },
    h("option", { value: "" }, "auto (the one that moved)"),
    ["left", "right"].map((a) => h("option", { value: a }, a)),
  );
  const dupBox = h("input", { type: "checkbox", name: "allow_duplicate", id: "upload-allow-duplicate" });
  const mapInput = h("textarea", { id: "upload-marker-map", placeholder: '{"shoulder": "RSHO", "elbow": "RLEP", "wrist": "RSPR", "fingertip": "RFTP"}' });
  const fileList = h("ul", { class: "filelist", id: "upload-list" });
  let queued = [];
  const drop = h("div", { class: "dropzone", id: "dropzone", tabindex: "0" }, "Drop C3D / Vicon CSV / TRC / CSV files here, or click to choose (several at once).");
  function showQueued() {
    clear(fileList, queued.map((f) => h("li", { "data-name": f.name }, `${f.name} (${(f.size / 1024).toFixed(0)} kB) `, h("span", { class: "muted" }, "ready"))));
  }
  drop.addEventListener("click", () => fileInput.click());
  drop.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") fileInput.click(); });
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    queued.push(...e.dataTransfer.files);
    showQueued();
  });
  fileInput.addEventListener("change", () => { queued.push(...fileInput.files); fileInput.value = ""; showQueued(); });
  const uploadMsg = h("div", { id: "upload-msg" });
  const uploadBtn = h("button", { class: "primary", id: "upload-button", type: "button" }, "Upload");
  uploadBtn.addEventListener("click", async () => {
    clear(uploadMsg);
    if (!uploadSubject.value) return clear(uploadMsg, errorBox("Choose the subject these trials belong to."));
    if (!queued.length) return clear(uploadMsg, errorBox("Add at least one trial file."));
    if (!taskSel.value) return clear(uploadMsg, errorBox("Say the task: a vertical bar, or point targets (jobs then fit the measured end points)."));
    let markerMap = mapInput.value.trim();
    if (markerMap) {
      try {
        JSON.parse(markerMap);
      } catch (err) {
        return clear(uploadMsg, errorBox(`Marker map is not valid JSON: ${err.message}`));
      }
    }
    uploadBtn.disabled = true;
    let ok = 0;
    const lis = fileList.querySelectorAll("li");
    for (const [i, f] of queued.entries()) {
      const li = lis[i];
      const status = li.querySelector("span");
      status.textContent = "uploading…";
      const fd = new FormData();
      fd.append("file", f, f.name);
      fd.append("subject_id", uploadSubject.value);
      if (condUpload.value.trim()) fd.append("condition", condUpload.value.trim());
      if (staticInput.files[0]) fd.append("static", staticInput.files[0], staticInput.files[0].name);
      if (markerMap) fd.append("marker_map", markerMap);
      fd.append("task", taskSel.value);
      if (barInput.value) fd.append("bar_distance", barInput.value);
      if (upSel.value) fd.append("up", upSel.value);
      if (armSel.value) fd.append("arm", armSel.value);
      if (dupBox.checked) fd.append("allow_duplicate", "true");
      try {
        const t = await api("/trials", { method: "POST", form: fd });
        ok += 1;
        clear(status, h("span", { class: "ok" }, "✓ stored as "), h("a", { href: href(`/trials/${t.id}`), class: "uploaded-link" }, `trial ${t.id}`));
      } catch (err) {
        clear(status, h("span", { class: "bad upload-error" }, `✗ ${err.message}`));
      }
    }
    uploadBtn.disabled = false;
    queued = queued.filter((_, i) => !lis[i].querySelector(".ok"));
    clear(uploadMsg, h("div", { class: ok ? "notice" : "error" }, `${ok} of ${lis.length} file(s) uploaded.`));
    load();
  });

  clear(
    main,
    h("h1", {}, "Trials"),
    h(
      "section",
      { class: "card" },
      h("div", { class: "row" }, field("subject", subjectSel), field("condition", condInput), field("search", search), knownConditions),
      h("div", { style: { marginTop: "0.6rem" } }, holder),
      msg,
    ),
    h(
      "section",
      { class: "card", id: "upload" },
      h("h2", {}, "Upload trials"),
      h("datalist", { id: "posture-list" }, ["P1", "P2", "P3", "P4", "P5"].map((p) => h("option", { value: p }))),
      h("div", { class: "row" }, field("subject", uploadSubject), field("condition label", condUpload), field("task", taskSel, "required"), field("bar distance (m)", barInput, "optional"), field("static trial", staticInput, "optional calibration file")),
      h("div", { class: "row" }, field("vertical axis", upSel, "the lab's up"), field("arm", armSel), field("store again", dupBox, "a file this subject already has")),
      h("div", { style: { margin: "0.6rem 0" } }, drop, fileInput, fileList),
      h("details", {}, h("summary", { class: "muted" }, "Marker map (optional JSON: role → marker label)"), mapInput),
      h("div", { class: "row", style: { marginTop: "0.6rem" } }, uploadBtn, h("button", { type: "button", id: "upload-clear", onclick: () => { queued = []; showQueued(); clear(uploadMsg); } }, "Clear the list")),
      uploadMsg,
    ),
  );
  load();
}

// ---------------- one trial ----------------

function col(arr, j) {
  return (arr || []).map((r) => (Array.isArray(r) ? r[j] : NaN));
}

export function parameterTable(features, { csvName = "parameters" } = {}) {
  const rows = FEATURE_COLUMNS.map(([k, label, title]) => ({ label, title, value: features?.[k] }));
  for (const [k, label] of [
    ["mean_velocity", "mean velocity (m/s)"],
    ["constant_error", "constant error (m)"],
    ["shoulder_amplitude_deg", "shoulder amplitude (°)"],
    ["elbow_amplitude_deg", "elbow amplitude (°)"],
    ["end_x", "end x (m)"],
    ["end_y", "end y (m)"],
  ]) {
    if (features && features[k] != null) rows.push({ label, value: features[k] });
  }
  return table(
    [
      { key: "label", label: "parameter", fmt: (v, r) => h("span", { title: r.title || "" }, v) },
      { key: "value", label: "value", num: true },
      { key: "title", label: "meaning", fmt: (v) => h("span", { class: "muted" }, v || "") },
    ],
    rows,
    { csvName },
  );
}

function armLength(trial, subject) {
  const seg = trial.segment_lengths || {};
  if (seg.upper_arm && seg.forearm_hand) return seg.upper_arm + seg.forearm_hand;
  if (subject?.upper_arm_length && subject?.forearm_hand_length) return subject.upper_arm_length + subject.forearm_hand_length;
  if (subject?.height) return (0.186 + 0.146 + 0.108) * subject.height;
  return null;
}

// TrialDetail.analysis is TrialAnalysis.to_dict(): the trajectory sits under "trajectory",
// its time runs from the onset (0) to the offset (MD); onset_s / offset_s are recording times.
export function trialData(trial) {
  const a = trial.analysis || {};
  const tr = a.trajectory || a;
  return {
    t: tr.t || [],
    hand: tr.hand || [],
    elbow: tr.elbow || [],
    theta: tr.theta || [],
    speed: tr.speed || [],
    speedLab: tr.finger_speed_lab || null,
    onset: a.onset_s,
    offset: a.offset_s,
    threshold: a.threshold,
    features: trial.features || a.features || {},
    segment_lengths: a.segment_lengths,
    plane: a.plane,
    armLength: a.arm_length,
    notes: a.notes || [],
    bar_x: trial.bar_distance ?? null,
    vertical: a.vertical || null,
    arm: a.arm || null,
  };
}

// The axis or side the analysis used (and why), else what was asked for at upload.
function readingText(used, asked, why, fallback) {
  if (used) return `${used}${asked ? " (chosen at upload)" : ""}${why ? ` · ${why}` : ""}`;
  return asked ? `${asked} (chosen at upload)` : `${fallback} (default)`;
}

export async function trialView(ctx) {
  const { main, params, onLeave } = ctx;
  const id = params[0];
  const trial = await api(`/trials/${id}`);
  let subject = null;
  try {
    subject = await api(`/subjects/${trial.subject_id}`);
  } catch {
    // the trial view still works without its subject's record
  }
  const d = trialData(trial);
  const L = d.armLength || armLength({ segment_lengths: d.segment_lengths }, subject);
  const barX = d.bar_x ?? (L ? BAR_FRACTION * L : null);
  const n = d.t.length;
  const hx = col(d.hand, 0);
  const hy = col(d.hand, 1);
  const ex = col(d.elbow, 0);
  const ey = col(d.elbow, 1);

  const meta = h(
    "dl",
    { class: "kv" },
    h("dt", {}, "subject"), h("dd", {}, subject ? h("a", { href: href("/trials", { subject_id: subject.id }) }, `${subject.name} (#${subject.id})`) : trial.subject_id),
    subject && Object.keys(subject.attributes || {}).length ? [h("dt", {}, "subject attributes"), h("dd", {}, attributesText(subject.attributes))] : null,
    h("dt", {}, "condition"), h("dd", { id: "trial-condition" }, trial.condition ? trial.condition : trial.condition_used ? `${trial.condition_used} (start-posture group; no label given)` : "–"),
    h("dt", {}, "task"), h("dd", { id: "trial-task" }, { bar: "a vertical bar", point: "point targets (jobs fit the measured end point)" }[trial.task] || "not said (a job takes the bar only when the trials' end points show one, else their measured end points)"),
    h("dt", {}, "file"), h("dd", {}, h("a", { href: `/trials/${id}/file` }, trial.filename || trial.file_name || "original file")),
    h("dt", {}, "format / rate"), h("dd", {}, `${fmt(trial.fmt)} · ${fmt(trial.rate)} Hz · ${fmt(trial.n_frames)} frames`),
    trial.static_filename ? [h("dt", {}, "static trial"), h("dd", {}, trial.static_filename)] : null,
    h("dt", {}, "vertical axis"), h("dd", { id: "trial-vertical" }, readingText(d.vertical?.axis, trial.up, d.vertical?.why, "the format's")),
    h("dt", {}, "arm"), h("dd", { id: "trial-arm" }, readingText(d.arm?.side, trial.arm, d.arm?.why, "auto"), d.arm?.mirrored ? " · mirrored into the right-arm convention" : ""),
    h("dt", {}, "onset / offset"), h("dd", {}, `${fmt(d.onset)} s / ${fmt(d.offset)} s`),
    d.plane ? [h("dt", {}, "movement plane"), h("dd", {}, `variance explained ${fmt(100 * (d.plane.variance_explained ?? NaN), 1)} % · tilt ${fmt(d.plane.tilt_deg, 1)}°`)] : null,
    d.segment_lengths ? [h("dt", {}, "segments (measured)"), h("dd", {}, `upper arm ${fmt(d.segment_lengths.upper_arm)} m · forearm+hand ${fmt(d.segment_lengths.forearm_hand)} m`)] : null,
    L ? [h("dt", {}, "arm length L"), h("dd", {}, trial.task === "point" ? `${fmt(L)} m` : `${fmt(L)} m · bar at x = ${fmt(barX)} m`)] : null,
    d.notes.length ? [h("dt", {}, "notes"), h("dd", {}, d.notes.join(" · "))] : null,
  );

  const top = h("div", { class: "grid2" });
  const bottom = h("div", { class: "grid3" });
  clear(
    main,
    h("h1", {}, `Trial ${id}`, trial.condition_used ?? trial.condition ? ` · ${trial.condition_used ?? trial.condition}` : ""),
    h("div", { class: "grid2" }, h("section", { class: "card" }, h("h2", {}, "Recording"), meta), h("section", { class: "card" }, h("h2", {}, "Parameters"), parameterTable(d.features, { csvName: `trial_${id}_parameters` }))),
    top,
    bottom,
  );
  if (!n) {
    top.append(errorBox("This trial has no processed trajectory."));
    return;
  }

  // Stick figure: shoulder (origin) → elbow → fingertip at the slider's sample.
  // A tight box around the arm's sweep and the bar, same scale on both axes.
  const allX = [0, ...ex, ...hx, ...(barX ? [barX] : [])].filter(Number.isFinite);
  const allY = [0, ...ey, ...hy, ...(barX && L ? [-0.527 * L, 0.527 * L] : [])].filter(Number.isFinite);
  const pad = 0.08 * Math.max(Math.max(...allX) - Math.min(...allX), Math.max(...allY) - Math.min(...allY));
  const xr = [Math.min(...allX) - pad, Math.max(...allX) + pad];
  const yr = [Math.min(...allY) - pad, Math.max(...allY) + pad];
  const stickAt = (k) => ({ x: [[0, ex[k], hx[k]]], y: [[0, ey[k], hy[k]]] });
  const stickTraces = [
    { x: hx, y: hy, mode: "lines", name: "fingertip path", line: { color: "#9aa5b1", width: 1.5 } },
    { x: ex, y: ey, mode: "lines", name: "elbow path", line: { color: "#c8ced4", width: 1, dash: "dot" } },
    { x: [0, ex[0], hx[0]], y: [0, ey[0], hy[0]], mode: "lines+markers", name: "arm", line: { color: COLORS[0], width: 4 }, marker: { size: 9 } },
  ];
  if (barX) stickTraces.push({ x: [barX, barX], y: [-(L || 1) * 0.527, (L || 1) * 0.527], mode: "lines", name: "bar (reachable part)", line: { color: "#444", width: 3 } });
  const stick = figure(top, {
    id: "fig-stick",
    title: "Stick figure (shoulder at the origin)",
    caption: "Planar arm in the movement plane; drag the slider or press play.",
    traces: stickTraces,
    layout: { xaxis: { title: { text: "x forward (m)" }, range: xr, constrain: "domain" }, yaxis: { title: { text: "y up (m)" }, range: yr, scaleanchor: "x", scaleratio: 1, constrain: "domain" } },
    height: 460,
  });
  const slider = h("input", { type: "range", min: 0, max: n - 1, value: 0, id: "time-slider" });
  const tlabel = h("span", { class: "mono" }, `t = ${fmt(d.t[0])} s`);
  const play = h("button", { class: "small", id: "play" }, "▶ play");
  stick.parentElement.append(h("div", { class: "player" }, play, slider, tlabel));

  // Path in the bar's frame: x measured from the bar, heights as fractions of L (RP's unit).
  const bx = barX ?? 0;
  const Ln = L || 1;
  figure(top, {
    id: "fig-path",
    title: "Fingertip path in the bar's frame",
    caption: L ? "x from the bar, y / L (the reached point RP is the end height)." : "Arm length unknown: metres from the shoulder.",
    traces: [
      { x: hx.map((x) => x - bx), y: hy.map((y) => y / Ln), mode: "lines", name: "fingertip", line: { color: COLORS[0], width: 2 } },
      { x: [hx[0] - bx], y: [hy[0] / Ln], mode: "markers", name: "start", marker: { color: COLORS[2], size: 10 } },
      { x: [hx[n - 1] - bx], y: [hy[n - 1] / Ln], mode: "markers", name: "end", marker: { color: COLORS[1], size: 10 } },
      { x: [0, 0], y: [-0.527, 0.527], mode: "lines", name: "bar", line: { color: "#444", width: 3 } },
    ],
    layout: { xaxis: { title: { text: "x − x_bar (m)" } }, yaxis: { title: { text: L ? "y / L" : "y (m)" }, scaleanchor: "x", scaleratio: L ? Ln : 1 } },
    height: 460,
  });

  // Speed between onset (t = 0) and offset (t = MD), found where the lab-frame fingertip speed
  // crosses the threshold fraction of its peak.
  const md = d.t[n - 1];
  const shapes = [
    { type: "line", x0: 0, x1: 0, yref: "paper", y0: 0, y1: 1, line: { color: COLORS[1], dash: "dash", width: 1.5 } },
    { type: "line", x0: md, x1: md, yref: "paper", y0: 0, y1: 1, line: { color: COLORS[1], dash: "dash", width: 1.5 } },
  ];
  const labels = [
    { x: 0, y: 1, yref: "paper", text: `onset ${fmt(d.onset, 2)} s`, showarrow: false, xanchor: "left", yanchor: "bottom", font: { color: COLORS[1], size: 11 } },
    { x: md, y: 1, yref: "paper", text: `offset ${fmt(d.offset, 2)} s`, showarrow: false, xanchor: "right", yanchor: "bottom", font: { color: COLORS[1], size: 11 } },
  ];
  const cursor = (t) => ({ type: "line", x0: t, x1: t, yref: "paper", y0: 0, y1: 1, line: { color: "#888", width: 1 } });
  const speedTraces = [{ x: d.t, y: d.speed, mode: "lines", name: "planar fingertip speed", line: { color: COLORS[0], width: 2 } }];
  if (d.speedLab && d.speedLab.length === n) {
    speedTraces.push({ x: d.t, y: d.speedLab, mode: "lines", name: "3-D speed (lab frame)", line: { color: COLORS[4], width: 1.5, dash: "dot" } });
    const thr = (d.threshold ?? 0.05) * Math.max(...d.speedLab);
    speedTraces.push({ x: [d.t[0], md], y: [thr, thr], mode: "lines", name: `${Math.round(100 * (d.threshold ?? 0.05))} % of peak`, line: { color: "#999", width: 1, dash: "dash" } });
  }
  const speedGd = figure(bottom, {
    id: "fig-speed",
    title: "Fingertip speed profile",
    caption: `Between onset and offset (dashed): MD = ${fmt(md)} s, PV = ${fmt(d.features.pv)} m/s at TPV = ${fmt(d.features.tpv)}.`,
    traces: speedTraces,
    layout: { xaxis: { title: { text: "t from onset (s)" } }, yaxis: { title: { text: "speed (m/s)" }, rangemode: "tozero" }, shapes: [...shapes, cursor(d.t[0])], annotations: labels },
    height: 340,
  });
  const deg = (r) => (r * 180) / Math.PI;
  const anglesGd = figure(bottom, {
    id: "fig-angles",
    title: "Joint angles",
    traces: [
      { x: d.t, y: col(d.theta, 0).map(deg), mode: "lines", name: "θ1 shoulder", line: { color: COLORS[0], width: 2 } },
      { x: d.t, y: col(d.theta, 1).map(deg), mode: "lines", name: "θ2 elbow", line: { color: COLORS[1], width: 2 } },
    ],
    layout: { xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "angle (°)" } }, shapes: [cursor(d.t[0])] },
    height: 340,
  });
  figure(bottom, {
    id: "fig-coupling",
    title: "Joint coupling",
    caption: `Elbow against shoulder angle; r² = ${fmt(d.features.joint_coupling_r2)}.`,
    traces: [{ x: col(d.theta, 0).map(deg), y: col(d.theta, 1).map(deg), mode: "lines", name: "θ2 vs θ1", line: { color: COLORS[3], width: 2 } }],
    layout: { xaxis: { title: { text: "θ1 shoulder (°)" } }, yaxis: { title: { text: "θ2 elbow (°)" } } },
    height: 340,
  });

  function show(k) {
    tlabel.textContent = `t = ${fmt(d.t[k])} s`;
    // (a figure still waiting for its turn to be drawn has nothing to move yet)
    if (stick.data) window.Plotly.restyle(stick, stickAt(k), [2]);
    if (speedGd.data) window.Plotly.relayout(speedGd, { [`shapes[${shapes.length}].x0`]: d.t[k], [`shapes[${shapes.length}].x1`]: d.t[k] });
    if (anglesGd.data) window.Plotly.relayout(anglesGd, { "shapes[0].x0": d.t[k], "shapes[0].x1": d.t[k] });
  }
  slider.addEventListener("input", () => show(Number(slider.value)));
  let timer = null;
  function stop() {
    if (timer) clearInterval(timer);
    timer = null;
    play.textContent = "▶ play";
  }
  play.addEventListener("click", () => {
    if (timer) return stop();
    play.textContent = "❚❚ pause";
    const dt = n > 1 ? ((d.t[n - 1] - d.t[0]) / (n - 1)) * 1000 : 20;
    // real time, but never faster than ~25 frames per second of redraws
    const step = Math.max(1, Math.round(40 / Math.max(dt, 1)));
    timer = setInterval(() => {
      let k = Number(slider.value) + step;
      if (k >= n) k = 0;
      slider.value = k;
      show(k);
    }, Math.max(dt * step, 40));
  });
  onLeave(stop);
}
