// reachlab dashboard: a hash-routed single page over the JSON API. Every view's state lives in
// its URL, so a reload or a shared link shows it again:
//   #/subjects?q=            subjects table, search, create, delete
//   #/trials?subject_id=&condition=&q=&offset=   trials table, filters, upload, delete
//   #/trials/ID              one trial: stick figure, path, speed, angles, parameters
//   #/jobs?status=&kind=&subject_id=&launch=     live job list, launch forms
//   #/jobs/ID                one job: progress, then its result by kind; compare results take
//                            ?view=paths|bar|dpaths|params|profiles (&model= for Fig. 10),
//                            study results ?subject=NAME&part=ioc|compare
//   #/study?job=ID           across subjects (a study job, or assembled from IOC jobs)
import { api } from "./api.js";
import { parseHash } from "./router.js";
import { clear, errorBox, h } from "./ui.js";
import { subjectsView, trialsView, trialView } from "./views/data.js";
import { jobsView, jobView } from "./views/jobs.js";
import { studyView } from "./views/study.js";

// [path, nav entry, view] (boot.js knows which draw figures: it preloads Plotly for those)
const ROUTES = [
  [/^\/?$/, "subjects", () => subjectsView],
  [/^\/subjects$/, "subjects", () => subjectsView],
  [/^\/trials$/, "trials", () => trialsView],
  [/^\/trials\/(\d+)$/, "trials", () => trialView],
  [/^\/jobs$/, "jobs", () => jobsView],
  [/^\/jobs\/(\d+)$/, "jobs", () => jobView],
  [/^\/study$/, "study", () => studyView],
];

let cleanup = null;
let generation = 0;

async function render() {
  const gen = ++generation;
  if (cleanup) {
    try {
      cleanup();
    } catch (err) {
      console.warn("cleanup failed", err);
    }
    cleanup = null;
  }
  const { path, query } = parseHash();
  const main = document.getElementById("main");
  delete main.dataset.rendered;
  const requested = location.hash || "#/";
  const route = ROUTES.find(([re]) => re.test(path));
  for (const a of document.querySelectorAll("#nav a")) {
    a.classList.toggle("active", route ? a.dataset.route === route[1] : false);
  }
  if (!route) {
    clear(main, h("h1", {}, "Not found"), h("p", {}, `No view at ${path}.`));
    main.dataset.rendered = requested;
    return;
  }
  const params = path.match(route[0]).slice(1);
  clear(main, h("p", { class: "muted" }, "Loading…"));
  const view = route[2]();
  const ctx = {
    main,
    params,
    query,
    // a view registers timers here; they stop when the user navigates away
    onLeave: (fn) => {
      const prev = cleanup;
      cleanup = () => {
        if (prev) prev();
        fn();
      };
    },
    alive: () => gen === generation,
  };
  try {
    await view(ctx);
  } catch (err) {
    if (gen !== generation) return;
    console.warn(err);
    clear(main, errorBox(err));
  }
  if (gen === generation) {
    main.dataset.view = route[1];
    // the hash this render drew (tests and scripts wait for it)
    main.dataset.rendered = requested;
  }
}

async function health() {
  const el = document.getElementById("health");
  try {
    const hres = await api("/health");
    el.textContent = `db ${hres.database ?? "?"} · broker ${hres.broker ?? "?"}`;
    el.className = `health ${hres.status === "ok" ? "ok" : "bad"}`;
  } catch (err) {
    el.textContent = "service unreachable";
    el.className = "health bad";
    el.title = err.message;
  }
}

// Once the server has API keys, every data route needs one. The key entered here goes to
// POST /session, which keeps it in an HttpOnly cookie: no script on any page can read it back.
async function showKey(btn) {
  try {
    const s = await api("/session");
    if (!s.auth) {
      btn.textContent = "API key: not needed";
      btn.title = "this server has no API keys (the embedded default)";
    } else if (s.caller) {
      btn.textContent = `API key: ${s.caller.name} (${s.caller.scope})`;
      btn.title = "click to change or forget the key";
    } else {
      btn.textContent = "API key needed";
      btn.title = "this server needs an API key (reachlab-admin keys create)";
    }
    btn.dataset.state = !s.auth ? "off" : s.caller ? "set" : "missing";
  } catch (err) {
    btn.textContent = "API key";
    btn.title = err.message;
  }
}

// A token kept by an earlier version of this page moves to the cookie, then leaves storage.
async function moveOldKey() {
  const old = localStorage.getItem("reachlab.token");
  if (old) {
    localStorage.removeItem("reachlab.token");
    await api("/session", { method: "POST", key: old }).catch((err) => console.warn(err));
  }
}

function keyButton() {
  const btn = document.getElementById("token-button");
  btn.addEventListener("click", async () => {
    const value = prompt("API key (empty to forget the one in use):", "");
    if (value === null) return;
    try {
      if (value.trim()) await api("/session", { method: "POST", key: value.trim() });
      else await api("/session", { method: "DELETE" });
    } catch (err) {
      alert(err.message);
    }
    await showKey(btn);
    render();
  });
  return showKey(btn);
}

window.addEventListener("hashchange", render);
// The view's requests do not wait for the key button's: the cookie goes with them anyway (on a
// loaded server GET /session took 50-230 ms before the first data request could leave).
moveOldKey().then(() => {
  render();
  keyButton();
});
health();
setInterval(health, 30000);
