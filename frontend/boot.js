// Runs before the dashboard's modules load: a page opened on a view with figures starts
// fetching and compiling Plotly now, beside them (ui.js loadPlotly waits for this script).
(() => {
  const figures = /^#\/(trials\/\d+|jobs\/\d+|study)(\?|$)/;
  if (!figures.test(location.hash)) return;
  const s = document.createElement("script");
  s.id = "plotly-js";
  s.src = document.documentElement.dataset.plotly || "/static/plotly.min.js";
  s.onerror = () => s.remove(); // loadPlotly then tries again
  document.head.append(s);
})();
