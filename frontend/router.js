// The dashboard's addresses: every view's state lives in its URL hash (#/path?query), so a
// reload or a shared link shows it again. Imports nothing; app.js and the views import it.

export function parseHash() {
  const raw = location.hash.replace(/^#/, "") || "/";
  const [path, qs = ""] = raw.split("?");
  return { path, query: Object.fromEntries(new URLSearchParams(qs)) };
}

export function href(path, query = {}) {
  const q = new URLSearchParams(
    Object.entries(query).filter(([, v]) => v !== undefined && v !== null && v !== ""),
  ).toString();
  return `#${path}${q ? `?${q}` : ""}`;
}

// Replace the query of the current view without adding history entries for every keystroke.
export function setQuery(query) {
  const { path } = parseHash();
  history.replaceState(null, "", href(path, query));
}
