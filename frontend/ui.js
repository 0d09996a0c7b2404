// Small DOM, table, figure and CSV helpers shared by the views.

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "style" && typeof v === "object") Object.assign(el.style, v);
    else if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "html") el.innerHTML = v;
    else if (v === true) el.setAttribute(k, "");
    else el.setAttribute(k, v);
  }
  append(el, children);
  return el;
}

function append(el, children) {
  for (const c of children.flat(Infinity)) {
    if (c == null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
}

export function clear(el, ...children) {
  el.replaceChildren();
  append(el, children);
  return el;
}

export function fmt(v, digits = 3) {
  if (v == null || v === "") return "–";
  if (typeof v === "number") {
    if (!Number.isFinite(v)) return String(v);
    if (Number.isInteger(v) && Math.abs(v) < 1e6) return String(v);
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(2);
    return v.toFixed(digits);
  }
  return String(v);
}

export function fmtTime(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  return d.toLocaleString(undefined, { hour12: false });
}

// ---------- CSV ----------

function csvCell(v) {
  if (v == null) return "";
  const s = typeof v === "object" ? JSON.stringify(v) : String(v);
  return /[",\n\r]/.test(s) ? `"${s.replaceAll('"', '""')}"` : s;
}

export function toCsv(columns, rows) {
  const lines = [columns.map(csvCell).join(",")];
  for (const r of rows) lines.push(r.map(csvCell).join(","));
  return `${lines.join("\n")}\n`;
}

export function download(filename, text, type = "text/csv") {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = h("a", { href: url, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

// The data behind any Plotly figure in long format: one row per point of every trace.
export function figureCsv(gd) {
  const rows = [];
  for (const [i, tr] of (gd.data || []).entries()) {
    const name = tr.name || `trace ${i}`;
    const xs = tr.x || [];
    const ys = tr.y || [];
    const n = Math.max(xs.length || 0, ys.length || 0);
    const err = tr.error_y && tr.error_y.array ? tr.error_y.array : null;
    for (let k = 0; k < n; k++) {
      rows.push([name, tr.type || "scatter", xs[k], ys[k], err ? err[k] : ""]);
    }
  }
  return toCsv(["trace", "type", "x", "y", "error_y"], rows);
}

// ---------- figures ----------

const CONFIG = {
  displaylogo: false,
  responsive: true,
  modeBarButtonsToRemove: ["lasso2d", "select2d"],
};

export const COLORS = [
  "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e",
  "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22",
];

export function baseLayout(extra = {}) {
  return {
    margin: { l: 60, r: 20, t: 30, b: 50 },
    font: { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12 },
    paper_bgcolor: "#fff",
    plot_bgcolor: "#fff",
    legend: { orientation: "h", y: -0.28, yanchor: "top" },
    hovermode: "closest",
    ...extra,
  };
}

// A titled card holding one Plotly figure, with PNG / SVG / CSV downloads.
// `csv` (optional) returns [columns, rows] for a tidier table than the generic trace dump.
export function figure(parent, { id, title, caption, traces, layout, height = 420, csv }) {
  const gd = h("div", { class: "plot", id, style: { height: `${height}px` } });
  const fname = (id || title || "figure").replace(/[^\w.-]+/g, "_");
  const buttons = h(
    "span",
    { class: "fig-actions" },
    h("button", { class: "small", onclick: () => img("png") }, "PNG"),
    h("button", { class: "small", onclick: () => img("svg") }, "SVG"),
    h(
      "button",
      {
        class: "small",
        onclick: () => {
          const text = csv ? toCsv(...csv()) : figureCsv(gd);
          download(`${fname}.csv`, text);
        },
      },
      "CSV",
    ),
  );
  function img(format) {
    window.Plotly.downloadImage(gd, { format, filename: fname, width: 1000, height });
  }
  const card = h(
    "section",
    { class: "card figure" },
    h("div", { class: "card-head" }, h("h3", {}, title), buttons),
    caption ? h("p", { class: "caption" }, caption) : null,
    gd,
  );
  parent.append(card);
  const lay = baseLayout(layout);
  window.Plotly.newPlot(gd, traces, lay, {
    ...CONFIG,
    toImageButtonOptions: { format: "png", filename: fname, width: 1000, height },
    // the modebar's camera gives PNG; this one gives SVG
    modeBarButtonsToAdd: [
      { name: "Download plot as SVG", icon: window.Plotly.Icons.disk, click: () => img("svg") },
    ],
  });
  // Plotly sizes a figure once; the grid around it may still change as later cards arrive.
  let pending = false;
  let lastWidth = gd.clientWidth;
  new ResizeObserver(() => {
    if (pending || !gd.isConnected || gd.clientWidth === lastWidth) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      lastWidth = gd.clientWidth;
      if (gd.isConnected) window.Plotly.Plots.resize(gd);
    });
  }).observe(gd);
  return gd;
}

// ---------- tables ----------

// columns: [{key, label, fmt?: (v,row)=>node|string, csv?: (row)=>value}]
export function table(columns, rows, { csvName, empty = "Nothing here yet.", caption } = {}) {
  const head = h("tr", {}, columns.map((c) => h("th", { title: c.title || "" }, c.label)));
  const body = rows.length
    ? rows.map((r) =>
        h(
          "tr",
          {},
          columns.map((c) => {
            const v = typeof c.key === "function" ? c.key(r) : r[c.key];
            const shown = c.fmt ? c.fmt(v, r) : fmt(v);
            return h("td", { class: c.num ? "num" : "" }, shown);
          }),
        ),
      )
    : [h("tr", {}, h("td", { colspan: columns.length, class: "empty" }, empty))];
  const t = h("table", { class: "data" }, h("thead", {}, head), h("tbody", {}, body));
  const wrap = h("div", { class: "table-wrap" });
  if (csvName || caption) {
    wrap.append(
      h(
        "div",
        { class: "table-head" },
        caption ? h("span", { class: "caption" }, caption) : h("span"),
        csvName
          ? h(
              "button",
              {
                class: "small",
                onclick: () => {
                  const cols = columns.filter((c) => c.csv !== false);
                  const data = rows.map((r) =>
                    cols.map((c) => {
                      if (typeof c.csv === "function") return c.csv(r);
                      return typeof c.key === "function" ? c.key(r) : r[c.key];
                    }),
                  );
                  download(`${csvName}.csv`, toCsv(cols.map((c) => c.label), data));
                },
              },
              "CSV",
            )
          : null,
      ),
    );
  }
  wrap.append(t);
  return wrap;
}

// ---------- misc widgets ----------

export function errorBox(err) {
  const text = err && err.message ? err.message : String(err);
  return h("div", { class: "error", role: "alert" }, h("pre", {}, text));
}

export function progressBar(fraction, label) {
  const f = Math.max(0, Math.min(1, Number(fraction) || 0));
  return h(
    "div",
    { class: "progress", title: label || "" },
    h("div", { class: "bar", style: { width: `${(100 * f).toFixed(1)}%` } }),
    h("span", { class: "pct" }, `${Math.round(100 * f)} %`),
  );
}

export function statusBadge(status) {
  return h("span", { class: `badge s-${status}` }, status);
}

// Tabs that live in the URL (?view=...), so every tab has a shareable address.
export function tabs(parent, entries, current, hrefFor) {
  const bar = h(
    "div",
    { class: "tabs", role: "tablist" },
    entries.map(([key, label]) =>
      h("a", { href: hrefFor(key), class: key === current ? "active" : "", role: "tab" }, label),
    ),
  );
  parent.append(bar);
  return bar;
}

export function field(label, input, hint) {
  return h("label", { class: "field" }, h("span", {}, label), input, hint ? h("small", {}, hint) : null);
}

export function mean(xs) {
  const v = xs.filter((x) => Number.isFinite(x));
  return v.length ? v.reduce((a, b) => a + b, 0) / v.length : NaN;
}

export function sd(xs) {
  const v = xs.filter((x) => Number.isFinite(x));
  if (v.length < 2) return 0;
  const m = mean(v);
  return Math.sqrt(v.reduce((a, b) => a + (b - m) ** 2, 0) / (v.length - 1));
}
