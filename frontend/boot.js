// Runs before the dashboard's modules load: a page opened on a view with figures starts
// fetching Plotly now, beside them, but does not run it yet: its start-up (a second or more on
// a loaded machine) would hold up the view, whose figures are first drawn as still previews
// (preview.js); ui.js loadPlotly runs it from the preloaded copy after them.
(() => {
  const figures = /^#\/(trials\/\d+|jobs\/\d+|study)(\?|$)/;
  if (!figures.test(location.hash)) return;
  const link = document.createElement("link");
  link.rel = "preload";
  link.as = "script";
  link.href = document.documentElement.dataset.plotly || "/static/plotly.min.js";
  document.head.append(link);
})();
