// Small DOM, table, figure and CSV helpers shared by the views.

import { preview } from "./preview.js";

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "style" && typeof v === "object") Object.assign(el.style, v);
    else if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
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
  const layout = {
    margin: { l: 60, r: 20, t: 30, b: 50 },
    font: { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12 },
    paper_bgcolor: "#fff",
    plot_bgcolor: "#fff",
    hovermode: "closest",
    // hover labels name the whole trace ("C4 torque change", not "C4 torque cha...")
    hoverlabel: { namelength: -1 },
    ...extra,
    // the legend in the traces' order (stacked bars: C1 first, not reversed)
    legend: { orientation: "h", y: -0.28, yanchor: "top", traceorder: "normal", ...(extra.legend || {}) },
  };
  if (!layout.xaxis) layout.xaxis = {};
  if (!layout.yaxis) layout.yaxis = {};
  // tick labels and axis titles get the margin they need instead of being cut at the edge
  for (const [k, v] of Object.entries(layout)) {
    if (/^[xy]axis\d*$/.test(k) && v && v.automargin === undefined) layout[k] = { ...v, automargin: true };
  }
  return layout;
}

// ---------- Plotly, loaded and drawn on demand ----------
// The bundle (Plotly's basic partial bundle, 1.2 MB; the full 4.8 MB one where it is not
// installed) is the largest script: only the views with figures load it (once per page, from
// the versioned address index.html names, which the browser keeps), and figures are drawn
// one at a time, those on the screen first, the rest after, between frames.

let plotlyLoading = null;
export function loadPlotly() {
  if (window.Plotly) return Promise.resolve(window.Plotly);
  if (!plotlyLoading) {
    plotlyLoading = new Promise((resolve, reject) => {
      // from the copy boot.js preloaded for a page opened on a view with figures, if any
      const s = document.createElement("script");
      s.id = "plotly-js";
      s.src = document.documentElement.dataset.plotly || "/static/plotly.min.js";
      document.head.append(s);
      s.addEventListener("load", () => resolve(window.Plotly));
      s.addEventListener("error", () => {
        plotlyLoading = null; // tried again by the next figure
        s.remove();
        reject(new Error(`Could not load the figure library (${s.src}).`));
      });
    });
  }
  return plotlyLoading;
}

const waiting = []; // figures to draw: {gd, draw, sketch, tries}
const drawing = new Map(); // gd -> promise of its drawing
let pumping = false;
const frame = () => new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));

function onScreen(gd) {
  const r = gd.getBoundingClientRect();
  return r.bottom > -100 && r.top < window.innerHeight + 100;
}

async function pump() {
  if (pumping) return;
  pumping = true;
  try {
    // every waiting figure's still preview on the screen first, then Plotly's start-up
    await frame();
    for (const w of waiting) w.sketch();
    await frame();
    await loadPlotly();
    while (waiting.length) {
      for (const w of waiting) w.sketch(); // figures added to the page since
      // on the screen first, then the rest of the page, then those not (yet) in it
      let i = waiting.findIndex((w) => w.gd.isConnected && onScreen(w.gd));
      if (i < 0) i = Math.max(0, waiting.findIndex((w) => w.gd.isConnected));
      const [w] = waiting.splice(i, 1);
      if (!w.gd.isConnected) {
        // not in the page yet (its view is still being built), or left behind by navigation
        if (++w.tries < 20) waiting.push(w);
        await frame();
        continue;
      }
      await w.draw();
      await frame(); // the browser paints what is drawn before the next figure
    }
  } catch (err) {
    for (const w of waiting.splice(0)) w.gd.replaceChildren(errorBox(err));
  } finally {
    pumping = false;
  }
}

// Draws gd now if it is still waiting (a download button pressed before its turn).
function drawNow(gd) {
  const i = waiting.findIndex((w) => w.gd === gd);
  if (i >= 0) waiting.splice(i, 1)[0].draw();
  return drawing.get(gd) || Promise.resolve();
}

// A titled card holding one Plotly figure, with PNG / SVG / CSV downloads; drawn when its turn
// comes (see above), or once `traces` resolves when it is a promise. Returns the plot's div;
// `gd.drawn` is the promise of its drawing.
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
        onclick: async () => {
          await drawNow(gd);
          const text = csv ? toCsv(...csv()) : figureCsv(gd);
          download(`${fname}.csv`, text);
        },
      },
      "CSV",
    ),
  );
  async function img(format) {
    await drawNow(gd);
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
  let done;
  gd.drawn = new Promise((r) => (done = r));
  const lay = () => baseLayout(layout);
  let sketched = null;
  // a still SVG of the figure until Plotly has drawn it (preview.js); once, when in the page
  const sketch = () => {
    if (sketched || gd.data || !gd.isConnected || !gd.clientWidth) return;
    try {
      sketched = preview(resolved, lay(), gd.clientWidth, gd.clientHeight);
      gd.append(sketched);
    } catch (err) {
      console.warn("no preview:", err); // the figure itself still comes
      sketched = true;
    }
  };
  let resolved = null;
  async function plot() {
    const Plotly = window.Plotly;
    await Plotly.newPlot(gd, await traces, lay(), {
      ...CONFIG,
      toImageButtonOptions: { format: "png", filename: fname, width: 1000, height },
      // the modebar's camera gives PNG; this one gives SVG
      modeBarButtonsToAdd: [
        { name: "Download plot as SVG", icon: Plotly.Icons.disk, click: () => img("svg") },
      ],
    });
    if (sketched instanceof Node) sketched.remove();
    done(gd);
    // Plotly sizes a figure once; the grid around it may still change as later cards arrive.
    let pending = false;
    let lastWidth = gd.clientWidth;
    new ResizeObserver(() => {
      if (pending || !gd.isConnected || gd.clientWidth === lastWidth) return;
      pending = true;
      requestAnimationFrame(() => {
        pending = false;
        lastWidth = gd.clientWidth;
        if (gd.isConnected) Plotly.Plots.resize(gd);
      });
    }).observe(gd);
  }
  const draw = () => {
    const p = plot().catch((err) => {
      console.warn(err);
      gd.replaceChildren(errorBox(err));
    });
    drawing.set(gd, p);
    return p;
  };
  const enqueue = (value) => {
    resolved = value;
    waiting.push({ gd, draw, sketch, tries: 0 });
    requestAnimationFrame(sketch); // before this frame's paint: the view is in the page by then
    pump();
  };
  if (traces && typeof traces.then === "function") {
    traces.then(enqueue, (err) => gd.replaceChildren(errorBox(err)));
  } else enqueue(traces);
  return gd;
}

// ---------- tables ----------

// columns: [{key, label, fmt?: (v,row)=>node|string, csv?: (row)=>value, num?, wrap?}]
// (wrap: long free text that wraps inside its cell instead of widening the table)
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
            return h("td", { class: [c.num ? "num" : "", c.wrap ? "wrap" : ""].join(" ").trim() || null }, shown);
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
