// A still SVG of a figure, drawn in a few milliseconds from the same traces and layout that
// Plotly is given, shown until Plotly (its start-up and a first drawing take seconds on a
// loaded machine) has drawn the interactive figure over it.  Only what a first look needs:
// the axes of each panel with their ticks and titles, panel titles, lines, markers and bars.
// Anything else (shapes, error bars, fills, hover) waits for Plotly.

const NS = "http://www.w3.org/2000/svg";
const DASH = { dot: "2,3", dash: "6,4", dashdot: "6,3,2,3", longdash: "10,4" };

function el(tag, attrs, parent) {
  const node = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v != null) node.setAttribute(k, v);
  if (parent) parent.append(node);
  return node;
}

const plain = (text) => String(text ?? "").replace(/<[^>]*>/g, "");
const finite = (v) => typeof v === "number" && Number.isFinite(v);

// Axis name of a trace ("x", "x2") -> its layout key ("xaxis", "xaxis2").
const axisKey = (ref, letter) => `${letter}axis${(ref || letter).slice(1)}`;

function isBar(t) {
  return t.type === "bar";
}

// The values a trace puts along one axis ("x" or "y"), bars as [base, top] spans.
function values(trace, letter, stackBase) {
  const along = trace.orientation === "h" ? (letter === "x" ? "y" : "x") : letter;
  const v = trace[letter] || [];
  if (!isBar(trace) || along === letter) return v;
  return v.flatMap((x, i) => [stackBase?.[i] ?? 0, (stackBase?.[i] ?? 0) + (finite(x) ? x : 0)]);
}

function niceTicks(lo, hi, target) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / target;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return out.map((v) => [v, v.toFixed(digits)]);
}

// Each axis: its domain in pixels, its range (given, else the data's with Plotly's 5 % pad on
// lines), categories for text values; equal scales where the layout anchors one to the other.
function axes(traces, layout, box) {
  const found = {};
  for (const t of traces) {
    for (const letter of ["x", "y"]) {
      const key = axisKey(t[`${letter}axis`], letter);
      const a = (found[key] ||= { key, letter, spec: layout[key] || {}, data: [], cats: [], bars: false });
      const along = t.orientation === "h" ? "x" : "y";
      if (isBar(t) && letter === along) a.bars = true;
      for (const v of values(t, letter, t._stackBase)) {
        if (typeof v === "string") {
          if (!a.cats.includes(v)) a.cats.push(v);
        } else if (finite(v)) a.data.push(v);
      }
    }
  }
  for (const a of Object.values(found)) {
    const [d0, d1] = a.spec.domain || [0, 1];
    a.px = a.letter === "x" ? [box.l + d0 * box.w, box.l + d1 * box.w] : [box.t + (1 - d1) * box.h, box.t + (1 - d0) * box.h];
    if (a.cats.length) {
      a.range = [-0.5, a.cats.length - 0.5];
    } else if (a.spec.range && a.spec.range.every(finite)) {
      a.range = [...a.spec.range];
    } else {
      let lo = Math.min(...a.data);
      let hi = Math.max(...a.data);
      if (!a.data.length) [lo, hi] = [0, 1];
      if (a.bars || a.spec.rangemode === "tozero") [lo, hi] = [Math.min(lo, 0), Math.max(hi, 0)];
      const pad = (hi - lo || Math.abs(hi) || 1) * 0.05;
      a.range = [a.bars && lo === 0 ? 0 : lo - pad, a.bars && hi === 0 ? 0 : hi + pad];
    }
  }
  // scaleanchor: one data unit the same length on both axes (times scaleratio)
  for (const a of Object.values(found)) {
    const other = a.spec.scaleanchor && found[axisKey(a.spec.scaleanchor, a.spec.scaleanchor[0])];
    if (!other) continue;
    const ratio = a.spec.scaleratio || 1;
    const len = (ax) => Math.abs(ax.px[1] - ax.px[0]);
    const per = (ax) => len(ax) / Math.abs(ax.range[1] - ax.range[0]);
    const scale = Math.min(per(other), per(a) / ratio);
    for (const [ax, s] of [[other, scale], [a, scale * ratio]]) {
      const want = s * Math.abs(ax.range[1] - ax.range[0]);
      const mid = (ax.px[0] + ax.px[1]) / 2;
      if ((ax.spec.constrain || a.spec.constrain) === "domain") ax.px = [mid - want / 2, mid + want / 2];
      else {
        const c = (ax.range[0] + ax.range[1]) / 2;
        const half = len(ax) / s / 2;
        ax.range = [c - half, c + half];
      }
    }
  }
  for (const a of Object.values(found)) {
    const [p0, p1] = a.letter === "x" ? a.px : [a.px[1], a.px[0]];
    const [r0, r1] = a.range;
    a.map = (v) => {
      const n = typeof v === "string" ? a.cats.indexOf(v) : v;
      return p0 + ((n - r0) / (r1 - r0)) * (p1 - p0);
    };
  }
  return found;
}

function drawAxis(svg, a, cross) {
  const g = el("g", { "font-size": 11, fill: "#444" }, svg);
  const [lo, hi] = a.range;
  // about one tick every 60-80 px, as Plotly's auto ticks
  const target = Math.max(2, Math.round(Math.abs(a.px[1] - a.px[0]) / (a.letter === "x" ? 80 : 60)));
  const ticks = a.cats.length ? a.cats.map((c) => [c, c]) : niceTicks(Math.min(lo, hi), Math.max(lo, hi), target);
  const title = plain(a.spec.title?.text ?? a.spec.title);
  if (a.letter === "x") {
    const y = cross.px[1];
    el("line", { x1: a.px[0], x2: a.px[1], y1: y, y2: y, stroke: "#444" }, g);
    for (const [v, label] of ticks) {
      const x = a.map(v);
      el("line", { x1: x, x2: x, y1: cross.px[0], y2: y, stroke: "#eee" }, g);
      el("text", { x, y: y + 14, "text-anchor": "middle" }, g).textContent = label;
    }
    if (title) el("text", { x: (a.px[0] + a.px[1]) / 2, y: y + 32, "text-anchor": "middle", "font-size": 12 }, g).textContent = title;
  } else {
    const x = cross.px[0];
    el("line", { x1: x, x2: x, y1: a.px[0], y2: a.px[1], stroke: "#444" }, g);
    for (const [v, label] of ticks) {
      const y = a.map(v);
      el("line", { x1: x, x2: cross.px[1], y1: y, y2: y, stroke: "#eee" }, g);
      el("text", { x: x - 4, y: y + 4, "text-anchor": "end" }, g).textContent = label;
    }
    if (title) {
      const cy = (a.px[0] + a.px[1]) / 2;
      el("text", { x: x - 40, y: cy, "text-anchor": "middle", "font-size": 12, transform: `rotate(-90 ${x - 40} ${cy})` }, g).textContent = title;
    }
  }
}

function drawTrace(svg, t, ax, ay, slot) {
  const color = t.line?.color || t.marker?.color || "#1f77b4";
  const g = el("g", { opacity: t.opacity ?? 1 }, svg);
  const xs = t.x || [];
  const ys = t.y || [];
  if (isBar(t)) {
    const h = t.orientation === "h";
    const [cat, val] = h ? [ay, ax] : [ax, ay];
    const base = t._stackBase || [];
    const step = Math.abs(cat.map(1) - cat.map(0)) || 20;
    const width = (step * 0.8) / slot.n;
    (h ? ys : xs).forEach((c, i) => {
      const v = (h ? xs : ys)[i];
      if (!finite(v)) return;
      const mid = cat.map(c) - (step * 0.8) / 2 + width * (slot.i + 0.5);
      const [a, b] = [val.map(base[i] ?? 0), val.map((base[i] ?? 0) + v)];
      const fill = Array.isArray(t.marker?.color) ? t.marker.color[i] : t.marker?.color || color;
      const [x, y, w, hh] = h ? [Math.min(a, b), mid - width / 2, Math.abs(b - a), width] : [mid - width / 2, Math.min(a, b), width, Math.abs(b - a)];
      el("rect", { x, y, width: w, height: hh, fill }, g);
    });
    return;
  }
  const mode = t.mode || (xs.length > 20 ? "lines" : "lines+markers");
  if (mode.includes("lines")) {
    let d = "";
    let pen = "M";
    xs.forEach((x, i) => {
      const y = ys[i];
      if (x == null || !finite(y)) return void (pen = "M");
      d += `${pen}${ax.map(x).toFixed(1)},${ay.map(y).toFixed(1)}`;
      pen = "L";
    });
    el("path", { d, fill: "none", stroke: t.line?.color || color, "stroke-width": t.line?.width ?? 2, "stroke-dasharray": DASH[t.line?.dash] }, g);
  }
  if (mode.includes("markers") && xs.length <= 500) {
    const r = (t.marker?.size ?? 6) / 2;
    xs.forEach((x, i) => {
      if (x == null || !finite(ys[i])) return;
      el("circle", { cx: ax.map(x), cy: ay.map(ys[i]), r, fill: t.marker?.color || color, "fill-opacity": t.marker?.opacity }, g);
    });
  }
}

// Stacked bars: each bar's base is the sum of the earlier traces' bars at its category.
function stackBars(traces, layout) {
  if (layout.barmode !== "stack" && layout.barmode !== "relative") return traces;
  const sums = {};
  return traces.map((t) => {
    if (!isBar(t)) return t;
    const h = t.orientation === "h";
    const [cats, vals] = [(h ? t.y : t.x) || [], (h ? t.x : t.y) || []];
    const base = (sums[`${t.xaxis || "x"}${t.yaxis || "y"}`] ||= new Map());
    const copy = { ...t, _stackBase: vals.map((_, i) => base.get(cats[i] ?? i) ?? 0) };
    vals.forEach((v, i) => base.set(cats[i] ?? i, (base.get(cats[i] ?? i) ?? 0) + (finite(v) ? v : 0)));
    return copy;
  });
}

// The preview of traces + layout in a gd of width x height px, as an <svg class="plot-preview">.
export function preview(traces, layout, width, height) {
  const shown = stackBars(
    traces.filter((t) => (t.type || "scatter") === "scatter" || isBar(t)).filter((t) => t.visible !== false && t.visible !== "legendonly"),
    layout,
  );
  const m = { l: 80, r: 80, t: 100, b: 80, ...(layout.margin || {}) };
  // a horizontal legend below the panels takes its rows' height out of them, as Plotly does:
  // its top at legend.y (a fraction of the panels' height below them)
  const legend = layout.legend || {};
  const named = shown.filter((t) => t.showlegend !== false && t.name).length;
  let plotH = height - m.t - m.b;
  if (layout.showlegend !== false && named > 1 && legend.orientation === "h" && (legend.y ?? 1) < 0) {
    const legendH = 19 * Math.ceil(named / Math.max(1, Math.floor(width / 170))) + 6;
    plotH = Math.min(plotH, (height - m.t - legendH) / (1 - legend.y));
  }
  const box = { l: m.l, t: m.t, w: Math.max(10, width - m.l - m.r), h: Math.max(10, plotH) };
  const svg = el("svg", { class: "plot-preview", width, height, viewBox: `0 0 ${width} ${height}`, "font-family": "system-ui, sans-serif", "aria-hidden": "true" });
  const found = axes(shown, layout, box);
  const pairs = new Map();
  for (const t of shown) pairs.set(`${axisKey(t.xaxis, "x")} ${axisKey(t.yaxis, "y")}`, [found[axisKey(t.xaxis, "x")], found[axisKey(t.yaxis, "y")]]);
  for (const [ax, ay] of pairs.values()) drawAxis(svg, ax, ay), drawAxis(svg, ay, ax);
  // grouped bars: side by side within a category, one slot per bar trace of the axes
  const group = layout.barmode === "group" || layout.barmode == null;
  const slots = {};
  for (const t of shown.filter(isBar)) (slots[`${t.xaxis}${t.yaxis}`] ||= []).push(t);
  for (const t of shown) {
    const list = slots[`${t.xaxis}${t.yaxis}`] || [t];
    const slot = group ? { i: list.indexOf(t), n: list.length } : { i: 0, n: 1 };
    drawTrace(svg, t, found[axisKey(t.xaxis, "x")], found[axisKey(t.yaxis, "y")], slot);
  }
  for (const a of layout.annotations || []) {
    if (a.xref !== "paper" || a.yref !== "paper") continue;
    const x = box.l + a.x * box.w;
    const y = box.t + (1 - a.y) * box.h - (a.yanchor === "bottom" ? 4 : 0);
    const anchor = { center: "middle", left: "start", right: "end" }[a.xanchor] || "middle";
    const text = el("text", { x, y, "text-anchor": anchor, "font-size": a.font?.size ?? 12, "font-weight": /<b>/.test(a.text) ? 600 : null }, svg);
    text.textContent = plain(a.text);
  }
  el("text", { x: width - 6, y: 14, "text-anchor": "end", "font-size": 11, fill: "#888" }, svg).textContent = "interactive figure loading…";
  return svg;
}
