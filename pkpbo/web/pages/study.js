"use strict";
// The engineer's overview of a study: one row per passenger, refreshed every 3 s; the plot of
// their recommendations redrawn when an answer or a passenger arrived.
let plotted = "";
function cell(row, text, cls) {
  const td = document.createElement(row.tagName === "THEAD" ? "th" : "td");
  td.textContent = text; if (cls) td.className = cls; row.appendChild(td); return td;
}
function link(td, href, text) {
  const a = document.createElement("a"); a.href = href; a.textContent = text; td.appendChild(a);
  td.appendChild(document.createTextNode(" "));
}
async function refresh() {
  const status = document.getElementById("status");
  let s;
  try {
    const r = await fetch("api/study");
    if (!r.ok) { status.textContent = `The server answered ${r.status}.`; status.className = "error"; return; }
    s = await r.json();
  } catch (err) { status.textContent = "Cannot reach the server; retrying ..."; status.className = "error"; return; }
  document.getElementById("study").textContent = s.study;
  const answers = s.passengers.reduce((n, p) => n + p.answers, 0);
  status.textContent = `${s.passengers.length} passenger(s), ${answers} answer(s) in all.`; status.className = "";
  const seen = s.passengers.map((p) => `${p.passenger}:${p.answers}:${p.recommended}`).join(";");
  if (seen !== plotted) {
    plotted = seen;
    document.getElementById("recommendations").src = `plots/recommendations.svg?seen=${Date.now()}`;
  }
  const table = document.getElementById("passengers");
  table.replaceChildren();
  const head = document.createElement("tr");
  const columns = ["passenger", "answers", "pending pair", "recommended theta", "pages"];
  if (s.earlier_passengers) columns.splice(4, 0, "weighs");
  columns.forEach((h) => {
    const th = document.createElement("th"); th.textContent = h; head.appendChild(th);
  });
  table.appendChild(head);
  for (const p of s.passengers) {
    const tr = document.createElement("tr");
    cell(tr, p.passenger, "key");
    cell(tr, String(p.answers));
    cell(tr, p.pending ? "yes" : "no");
    cell(tr, p.recommended ? p.recommended.map((v) => v.toFixed(3)).join(", ") : "none yet");
    if (s.earlier_passengers) cell(tr, p.weighs, "key");
    const pages = cell(tr, "", "key");
    link(pages, p.page, "passenger");
    link(pages, p.engineer_page, "engineer");
    table.appendChild(tr);
  }
}
refresh();
setInterval(refresh, 3000);
