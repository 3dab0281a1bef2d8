"""The operator page's HTML, style and script: served by the server itself, nothing loaded from elsewhere.

The page is a shell that holds no data; its script polls ``/ui/state`` once a second and fetches each
decision's picture, sending the API key (asked for once, kept for the browser tab) in the same
``X-API-Key`` header as any API client.
"""

from __future__ import annotations

# Only the page's own assets and the pictures it fetched (blob: URLs) may load; no inline script.
CONTENT_SECURITY_POLICY = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; connect-src 'self'; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)

PAGE_HTML = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>ADQN cell: operator page</title>
<link rel="stylesheet" href="/ui/page.css">
<script src="/ui/page.js" defer></script>
</head>
<body>
<header>
  <h1>ADQN cell</h1>
  <div>model <b id="model-id">-</b></div>
  <div id="counters">
    requests <b id="requests">-</b> &middot; 4xx <b id="errors-4xx">-</b> &middot;
    5xx <b id="errors-5xx">-</b> &middot; p50 <b id="p50">-</b> &middot; p95 <b id="p95">-</b>
  </div>
  <div id="status">connecting</div>
</header>
<form id="key-form" hidden>
  This server needs its API key: <input id="key" type="password" autocomplete="off">
  <button type="submit">Use key</button>
</form>
<p id="recording"></p>
<main id="decisions"></main>
</body>
</html>
"""

PAGE_CSS = """
body { font-family: sans-serif; margin: 0; background: #f4f4f4; color: #222; }
header { display: flex; gap: 2em; align-items: baseline; padding: 0.6em 1em; background: #223; color: #eee; }
header h1 { font-size: 1.2em; margin: 0; }
#status { margin-left: auto; font-size: 0.9em; }
form, #recording { margin: 0.6em 1em; }
main { display: flex; flex-wrap: wrap; gap: 1em; padding: 0 1em 1em; }
.decision { background: #fff; border: 1px solid #ccc; padding: 0.5em; font-size: 0.85em; width: 480px; }
.decision h2 { font-size: 1em; margin: 0 0 0.3em; }
.decision img { display: block; width: 480px; image-rendering: pixelated; }
.decision table { border-collapse: collapse; margin-top: 0.3em; }
.decision td, .decision th { padding: 0 0.6em 0 0; text-align: right; }
.timings { color: #555; margin-top: 0.3em; }
"""

PAGE_JS = r"""
"use strict";
const KEY_ITEM = "adqn-api-key";
const pictures = new Map();  // decision id -> blob URL
let shown = "";

function headers() {
  const key = sessionStorage.getItem(KEY_ITEM);
  return key ? {"X-API-Key": key} : {};
}

function text(id, value) { document.getElementById(id).textContent = value; }

function ms(seconds) { return seconds === null ? "-" : (seconds * 1000).toFixed(1) + " ms"; }

async function picture(decision, img) {
  if (!pictures.has(decision.id)) {
    const answer = await fetch(decision.picture, {headers: headers()});
    if (!answer.ok) { img.alt = "picture gone (" + answer.status + ")"; return; }
    pictures.set(decision.id, URL.createObjectURL(await answer.blob()));
  }
  img.src = pictures.get(decision.id);
}

function card(decision) {
  const box = document.createElement("section");
  box.className = "decision";
  box.dataset.id = decision.id;
  const title = document.createElement("h2");
  title.textContent = "#" + decision.id + " at " + new Date(decision.stamp * 1000).toLocaleTimeString()
    + " (rotation " + decision.rotation + ")";
  const img = document.createElement("img");
  img.alt = "heightmaps, Q maps and top actions of decision " + decision.id;
  picture(decision, img);
  const table = document.createElement("table");
  table.innerHTML = "<tr><th>#</th><th>primitive</th><th>Q</th><th>rotation</th><th>pixel</th></tr>";
  for (const action of decision.actions) {
    const row = table.insertRow();
    for (const cell of [action.rank + 1, action.primitive, action.q.toFixed(3), action.rotation,
                        action.pixel.join(", ")]) {
      row.insertCell().textContent = cell;
    }
  }
  const timings = document.createElement("div");
  timings.className = "timings";
  timings.textContent = Object.entries(decision.timings).map(([stage, s]) => stage + " " + ms(s)).join(" | ");
  box.append(title, img, table, timings);
  return box;
}

function show(state) {
  text("model-id", state.model_id);
  text("requests", state.counters.requests);
  text("errors-4xx", state.counters.errors_4xx);
  text("errors-5xx", state.counters.errors_5xx);
  text("p50", ms(state.counters.p50_s));
  text("p95", ms(state.counters.p95_s));
  text("recording", state.recording === 0 ? "Recording of decisions is off (ADQN_UI_DECISIONS=0)."
    : "The last " + state.recording + " decisions, newest first.");
  const ids = state.decisions.map((d) => d.id).join(",");
  if (ids === shown) return;
  shown = ids;
  const kept = new Set(state.decisions.map((d) => d.id));
  for (const [id, url] of pictures) {
    if (!kept.has(id)) { URL.revokeObjectURL(url); pictures.delete(id); }
  }
  document.getElementById("decisions").replaceChildren(...state.decisions.map(card));
}

async function poll() {
  try {
    const answer = await fetch("/ui/state", {headers: headers(), cache: "no-store"});
    if (answer.status === 401) {
      document.getElementById("key-form").hidden = false;
      text("status", "needs the API key");
      return;
    }
    if (!answer.ok) { text("status", "server answered " + answer.status); return; }
    show(await answer.json());
    text("status", "live, updated " + new Date().toLocaleTimeString());
  } catch (err) {
    text("status", "server unreachable: " + err);
  } finally {
    setTimeout(poll, 1000);
  }
}

document.getElementById("key-form").addEventListener("submit", (event) => {
  event.preventDefault();
  sessionStorage.setItem(KEY_ITEM, document.getElementById("key").value);
  document.getElementById("key-form").hidden = true;
  shown = "";
});
poll();
"""
