// off loopback the server keeps the token in an HttpOnly cookie: same-origin fetches carry it
const headers = {};
const NS = "http://www.w3.org/2000/svg";
let current = null;

function scale(values, lo, hi, size, pad) {
  const min = Math.min(...values), max = Math.max(...values), span = (max - min) || 1;
  return v => lo + pad + (v - min) / span * (hi - lo - 2 * pad) * size;
}
function lines(svg, series) {
  svg.innerHTML = "";
  const all = series.filter(s => s.x);
  if (!all.length) return;
  const xs = all.flatMap(s => s.x), ys = all.flatMap(s => s.y);
  const w = +svg.getAttribute("width"), h = +svg.getAttribute("height");
  const fx = scale(xs, 0, w, 1, 30), fy = v => h - scale(ys, 0, h, 1, 20)(v);
  for (const s of all) {
    const p = document.createElementNS(NS, "polyline");
    p.setAttribute("points", s.x.map((x, i) => `${fx(x)},${fy(s.y[i])}`).join(" "));
    p.setAttribute("class", s.cls);
    svg.appendChild(p);
  }
  const label = document.createElementNS(NS, "text");
  label.setAttribute("x", 4); label.setAttribute("y", 14); label.setAttribute("font-size", 11);
  label.textContent = `${Math.min(...ys).toFixed(0)} - ${Math.max(...ys).toFixed(0)}`;
  svg.appendChild(label);
}
function points(svg, series) {
  svg.innerHTML = "";
  const w = +svg.getAttribute("width"), c = w / 2, r = w / 2 - 10;
  const ring = document.createElementNS(NS, "circle");
  ring.setAttribute("cx", c); ring.setAttribute("cy", c); ring.setAttribute("r", r);
  ring.setAttribute("fill", "none"); ring.setAttribute("stroke", "#bbb"); svg.appendChild(ring);
  for (const s of series) for (let i = 0; i < s.x.length; i += 2) {
    const d = document.createElementNS(NS, "circle");
    d.setAttribute("cx", c + s.x[i] * r); d.setAttribute("cy", c - s.y[i] * r); d.setAttribute("r", 1.5);
    d.setAttribute("class", s.cls); svg.appendChild(d);
  }
}
function row(cells, tag) { return "<tr>" + cells.map(c => `<${tag || "td"}>${c}</${tag || "td"}>`).join("") + "</tr>"; }
function fmt(theta) { return theta ? "[" + theta.map(t => t.toFixed(2)).join(", ") + "]" : "-"; }

async function refresh() {
  let e;
  try { const r = await fetch("/api/engineer", {headers}); if (!r.ok) return; e = await r.json(); } catch (err) { return; }
  current = e;
  document.getElementById("answers").textContent = `: ${e.answers} answer(s)`;
  const status = document.getElementById("status");
  status.className = e.error ? "error" : "";
  status.textContent = e.error ? e.error : e.planning
    ? `planning the next rides: ${(e.progress || {}).stage || ""} (${(e.progress || {}).step || 0}/${(e.progress || {}).steps || 3})`
    : `pair ${e.pending ? e.pending.pair_id : "-"} waiting for the passenger's answer` + (e.driving ? `; driving ride ${e.driving.toUpperCase()}` : "");
  const p = e.pending;
  document.getElementById("pair").innerHTML = row(["ride", "theta", "lap time [s]", "braking [g]", "cornering [g]", "typical [g]", "feel"], "th") +
    (p ? ["a", "b"].map(k => row([k.toUpperCase(), fmt(p[k].theta), p[k].lap_time_s ?? "-", p[k].peak_braking_g ?? "-",
                                  p[k].peak_cornering_g ?? "-", p[k].typical_g ?? "-", p[k].comfort ?? p[k].error])).join("") : "");
  const prof = p ? e.profiles : {};
  lines(document.getElementById("speed"), ["a", "b"].map(k => prof[k] ? {x: prof[k].s_m, y: prof[k].v_kmh, cls: k} : {}));
  points(document.getElementById("gg"), ["a", "b"].filter(k => prof[k]).map(k => ({x: prof[k].a_y_g, y: prof[k].a_x_g, cls: k})));
  const best = e.best[e.best.length - 1], previous = e.best.length > 1 ? e.best[0] : null;
  lines(document.getElementById("best-speed"), [previous ? {x: previous.profile.s_m, y: previous.profile.v_kmh, cls: "previous"} : {},
                                                  best ? {x: best.profile.s_m, y: best.profile.v_kmh, cls: "best"} : {}]);
  document.getElementById("best-caption").textContent = best
    ? `best theta ${fmt(best.theta)} after ${best.answers} answer(s), lap ${best.lap_time_s} s (green)` +
      (previous ? ` vs previous best ${fmt(previous.theta)} (grey)` : "")
    : "no best theta yet";
  document.getElementById("prior").textContent = JSON.stringify({prior: e.prior, settings: e.settings}, null, 1);
}
async function refreshHistory() {
  try {
    const r = await fetch("/api/history", {headers}); if (!r.ok) return;
    const rows = await r.json();
    const keys = rows.length ? Object.keys(rows[0]) : [];
    document.getElementById("history").innerHTML = row(keys, "th") +
      rows.map(h => row(keys.map(k => typeof h[k] === "number" && !Number.isInteger(h[k]) ? h[k].toFixed(3) : h[k] ?? ""))).join("");
  } catch (err) {}
}
for (const b of document.querySelectorAll("button[data-ride]")) b.addEventListener("click", async () => {
  if (!current || !current.pending) return;
  await fetch("/api/driving", {method: "POST", headers: {...headers, "Content-Type": "application/json"},
    body: JSON.stringify({pair_id: current.pending.pair_id, ride: b.dataset.ride || null})});
  refresh();
});
refresh(); refreshHistory();
setInterval(refresh, 1500); setInterval(refreshHistory, 5000);
