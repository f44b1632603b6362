// off loopback the server keeps the token in an HttpOnly cookie: same-origin fetches carry it
let current = null, plotsKey = null;

// one rounding rule for every number on the page: two decimals (integers as they are)
function num(v) { return typeof v === "number" && !Number.isInteger(v) ? v.toFixed(2) : (v ?? "-"); }
function row(cells, tag) { return "<tr>" + cells.map(c => `<${tag || "td"}>${c}</${tag || "td"}>`).join("") + "</tr>"; }
function answersText(n) { return n === 1 ? "1 answer" : `${n} answers`; }

function refreshPlots(e) {
  const best = e.best.length ? e.best[e.best.length - 1] : null;
  const key = `${e.pending ? e.pending.pair_id : "-"}|${best ? best.answers + ":" + best.theta.join(",") : "-"}`;
  if (key === plotsKey) return;
  plotsKey = key;
  for (const name of ["pair-speed", "pair-gg", "best-speed"])
    document.getElementById(name).src = `plots/${name}.svg?v=${encodeURIComponent(key)}`;
}

async function refresh() {
  let e;
  try { const r = await fetch("api/engineer"); if (!r.ok) return; e = await r.json(); } catch (err) { return; }
  current = e;
  const names = e.theta_names;
  document.getElementById("answers").textContent = `(${answersText(e.answers)})`;
  const status = document.getElementById("status");
  status.className = e.error ? "error" : "";
  status.textContent = e.error ? e.error : e.planning
    ? `Planning the next pair: ${(e.progress || {}).stage || ""}`
    : `Pair ${e.pending ? e.pending.pair_id : "-"} is waiting for the passenger's answer` +
      (e.driving ? `; ride ${e.driving.toUpperCase()} is being driven` : "");
  const p = e.pending;
  document.getElementById("pair").innerHTML =
    row(["ride", ...names.map(n => `theta ${n}`), "lap time [s]", "peak braking [g]", "peak cornering [g]",
         "typical [g]", "feel"], "th") +
    (p ? ["a", "b"].map(k => row([k.toUpperCase(), ...p[k].theta.map(num), num(p[k].lap_time_s),
                                  num(p[k].peak_braking_g), num(p[k].peak_cornering_g), num(p[k].typical_g),
                                  p[k].comfort ?? p[k].error ?? "-"])).join("") : "");
  for (const b of document.querySelectorAll("button[data-ride]"))
    b.setAttribute("aria-pressed", String(!!p && (e.driving || "") === b.dataset.ride));
  refreshPlots(e);
  const best = e.best[e.best.length - 1], previous = e.best.length > 1 ? e.best[0] : null;
  const named = theta => theta.map((t, i) => `${names[i]} ${num(t)}`).join(", ");
  document.getElementById("best-caption").textContent = best
    ? `Best theta after ${answersText(best.answers)}: ${named(best.theta)} (lap ${num(best.lap_time_s)} s)` +
      (previous ? `; previous best: ${named(previous.theta)}` : "")
    : "No best theta yet.";
  const settings = {"prior file": e.prior.file ?? "none (standard PBO)", "prior sha256": e.prior.sha256 ?? "-",
                    ...e.settings};
  document.getElementById("settings").innerHTML = row(["setting", "value"], "th") +
    Object.entries(settings).map(([k, v]) => `<tr><td class="key">${k}</td><td class="key">${
      Array.isArray(v) ? JSON.stringify(v) : num(v)}</td></tr>`).join("");
}

async function refreshHistory() {
  try {
    const r = await fetch("api/history"); if (!r.ok) return;
    const rows = await r.json();
    const keys = rows.length ? Object.keys(rows[0]) : [];
    document.getElementById("history").innerHTML = row(keys, "th") +
      rows.map(h => row(keys.map(k => num(h[k]) === "-" ? "" : num(h[k])))).join("");
  } catch (err) {}
}

for (const b of document.querySelectorAll("button[data-ride]")) b.addEventListener("click", async () => {
  if (!current || !current.pending) return;
  await fetch("api/driving", {method: "POST", headers: {"Content-Type": "application/json"},
    body: JSON.stringify({pair_id: current.pending.pair_id, ride: b.dataset.ride || null})});
  refresh();
});
refresh(); refreshHistory();
setInterval(refresh, 1500); setInterval(refreshHistory, 5000);
