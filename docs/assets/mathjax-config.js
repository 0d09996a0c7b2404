// MathJax (loaded from assets/vendor/mathjax/, copied from node_modules by scripts/mkdocs_hooks.py)
// reads the \( \) and \[ \] that pymdownx.arithmatex leaves in span/div.arithmatex.
window.MathJax = {
  tex: { inlineMath: [["\\(", "\\)"]], displayMath: [["\\[", "\\]"]] },
  options: { ignoreHtmlClass: ".*|", processHtmlClass: "arithmatex" },
  svg: { fontCache: "global" },
};
