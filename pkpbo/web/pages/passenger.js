// off loopback the server keeps the token in an HttpOnly cookie: same-origin fetches carry it
const headers = {};
let state = null, busy = false;

function describe(ride) {
  if (!ride) return "";
  if (ride.error) return `<dt>not planned</dt><dd>${ride.error}</dd>`;
  return `<dt>lap time</dt><dd>${ride.lap_time_s.toFixed(1)} s</dd>` +
         `<dt>peak braking</dt><dd>${ride.peak_braking_g.toFixed(2)} g</dd>` +
         `<dt>peak cornering</dt><dd>${ride.peak_cornering_g.toFixed(2)} g</dd>` +
         `<dt>typical</dt><dd>${ride.typical_g.toFixed(2)} g</dd>` +
         `<dt>feel</dt><dd>${ride.comfort}</dd>`;
}

function render() {
  const pending = state && state.pending;
  document.getElementById("answers").textContent = state ? `${state.answers} answer(s) so far` : "";
  const status = document.getElementById("status");
  status.className = state && state.error ? "error" : "";
  if (!state) status.textContent = "connecting ...";
  else if (state.error) status.textContent = state.error;
  else if (state.planning) {
    const p = state.progress || {};
    status.textContent = `Planning the next rides ... ${p.stage || ""} (${p.step || 0}/${p.steps || 3})`;
  } else status.textContent = pending ? "After both rides, tap the one you preferred." : "";
  for (const name of ["a", "b"]) {
    const card = document.getElementById("ride-" + name);
    card.querySelector("dl").innerHTML = pending ? describe(pending[name]) : "";
    card.classList.toggle("driving", !!pending && state.driving === name);
  }
  for (const b of document.querySelectorAll("button[data-winner]")) b.disabled = busy || !pending;
  document.getElementById("undo").disabled = busy || !state || state.answers === 0;
}

let soon = null;  // a quick re-poll while the next pair is planned (often ready within a fraction of a second)
async function refresh() {
  try {
    const r = await fetch("/api/state", {headers});
    if (r.ok) state = await r.json();
    else toast((await r.json()).error, true);
  } catch (e) { /* offline for a moment: keep the last state */ }
  render();
  if (state && state.planning && soon === null) soon = setTimeout(() => { soon = null; refresh(); }, 150);
}

function toast(text, error) {
  const t = document.getElementById("toast");
  t.textContent = text; t.className = error ? "error" : "";
}

async function post(url, body) {
  if (busy) return;
  busy = true; render();
  try {
    const r = await fetch(url, {method: "POST", headers: {...headers, "Content-Type": "application/json"},
                                body: JSON.stringify(body)});
    const reply = await r.json();
    if (r.ok) toast(url.endsWith("undo") ? `Last answer withdrawn (${reply.answers} left).`
                    : `Recorded: ${reply.recorded === "none" ? "no preference" : "Ride " + reply.recorded.toUpperCase()}.`);
    else toast(reply.error, true);
  } catch (e) { toast("No connection: nothing was recorded; try again.", true); }
  busy = false;
  await refresh();
}

for (const b of document.querySelectorAll("button[data-winner]"))
  b.addEventListener("click", () => state && state.pending &&
    post("/api/answer", {pair_id: state.pending.pair_id, winner: b.dataset.winner}));
document.getElementById("undo").addEventListener("click", () => state && state.last_answer_id !== null &&
  post("/api/undo", {pair_id: state.last_answer_id}));
refresh();
setInterval(refresh, 1000);
