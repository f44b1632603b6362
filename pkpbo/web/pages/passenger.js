// off loopback the server keeps the token in an HttpOnly cookie: same-origin fetches carry it
let state = null, busy = false, undoArmed = null;

function answersText(n) {
  return n === 0 ? "No answers yet" : n === 1 ? "1 answer so far" : `${n} answers so far`;
}

// how one ride differs from the other, in words a passenger feels
function differences(ride, other) {
  if (!ride) return [];
  if (ride.error) return ["could not be planned: skip this pair with No preference"];
  if (!other || other.error) return [`lap of ${ride.lap_time_s.toFixed(1)} s`];
  const out = [], dt = other.lap_time_s - ride.lap_time_s;
  const db = ride.peak_braking_g - other.peak_braking_g, dc = ride.peak_cornering_g - other.peak_cornering_g;
  out.push(Math.abs(dt) < 0.5 ? "about as quick" : dt > 0 ? `quicker lap (${dt.toFixed(1)} s faster)`
                                                            : `slower lap (${(-dt).toFixed(1)} s slower)`);
  if (Math.abs(db) >= 0.03) out.push(db > 0 ? "brakes harder" : "brakes more gently");
  if (Math.abs(dc) >= 0.03) out.push(dc > 0 ? "takes the corners faster" : "takes the corners calmer");
  if (out.length === 1 && Math.abs(dt) < 0.5) out.push("feels much the same");
  return out;
}

function describe(name, pending) {
  const ride = pending[name], other = pending[name === "a" ? "b" : "a"];
  const items = differences(ride, other).map(t => `<li>${t}</li>`).join("");
  const lap = ride && !ride.error ? `<span class="lap">lap ${ride.lap_time_s.toFixed(1)} s</span>` : "";
  return items + (lap ? `<li class="lap">${lap}</li>` : "");
}

function planningText() {
  return state.answers > 0 ? "Planning the next pair ... Your answers are saved." : "Planning the first pair ...";
}

function render() {
  const pending = state && state.pending;
  document.getElementById("answers").textContent = state ? answersText(state.answers) : "";
  const status = document.getElementById("status");
  status.className = state && state.error ? "error" : "";
  if (!state) status.textContent = "Connecting ...";
  else if (state.error) status.textContent = `${state.error} Tap Undo to go back one answer, or ask the engineer.`;
  else if (state.planning) status.textContent = planningText();
  else status.textContent = pending ? "After both rides, tap the one you preferred." : "";
  for (const name of ["a", "b"]) {
    const card = document.getElementById("ride-" + name);
    const html = pending ? describe(name, pending) : "";
    const list = card.querySelector("ul");
    if (list.innerHTML !== html) list.innerHTML = html;
    card.classList.toggle("driving", !!pending && state.driving === name);
  }
  for (const b of document.querySelectorAll("button[data-winner]")) b.disabled = busy || !pending;
  document.getElementById("undo").disabled = busy || !state || state.last_answer_id === null;
}

let soon = null;  // a quick re-poll while the next pair is planned (often ready within a fraction of a second)
async function refresh() {
  try {
    const r = await fetch("api/state");
    if (r.ok) state = await r.json();
    else toast(plainError(r.status), true);
  } catch (e) { /* offline for a moment: keep the last state */ }
  render();
  if (state && state.planning && soon === null) soon = setTimeout(() => { soon = null; refresh(); }, 150);
}

function toast(text, error) {
  const t = document.getElementById("toast");
  t.textContent = text; t.className = error ? "error" : "";
}

function plainError(status) {
  if (status === 409) return "That pair was already answered. Here is the current one.";
  if (status === 401) return "This device needs the full link. Ask the engineer for it.";
  if (status === 413 || status === 415 || status === 400) return "That did not work. Reload the page and try again.";
  return "Something went wrong. Nothing was saved; try again.";
}

async function post(url, body, working, done) {
  if (busy) return;
  busy = true; toast(working); render();
  const y = window.scrollY;
  try {
    const r = await fetch(url, {method: "POST", headers: {"Content-Type": "application/json"},
                                body: JSON.stringify(body)});
    const reply = await r.json().catch(() => ({}));
    if (r.ok) toast(done(reply));
    else toast(plainError(r.status), true);
  } catch (e) { toast("No connection: nothing was saved. Try again.", true); }
  busy = false;
  await refresh();
  window.scrollTo(0, y);  // the view keeps its place
}

function answer(button) {
  if (!state || !state.pending || busy) return;
  const winner = button.dataset.winner;
  post("api/answer", {pair_id: state.pending.pair_id, winner}, "Saving ...",
       () => `Saved: ${winner === "none" ? "no preference" : "Ride " + winner.toUpperCase()}.`);
}

// Undo needs two taps: the first arms it for 3 s, so a stray touch withdraws nothing
function undo(button) {
  if (!state || state.last_answer_id === null || busy) return;
  if (undoArmed === null) {
    button.classList.add("confirm"); button.textContent = "Tap again to undo";
    undoArmed = setTimeout(disarmUndo, 3000);
    return;
  }
  disarmUndo();
  post("api/undo", {pair_id: state.last_answer_id}, "Undoing ...",
       reply => `Last answer undone. ${answersText(reply.answers)}.`);
}

function disarmUndo() {
  clearTimeout(undoArmed); undoArmed = null;
  const button = document.getElementById("undo");
  button.classList.remove("confirm"); button.textContent = "Undo last answer";
}

for (const b of document.querySelectorAll("button")) {
  // pressed within a frame of the touch, before the click and the server's reply
  b.addEventListener("pointerdown", () => { if (!b.disabled) b.classList.add("pressed"); });
  for (const end of ["pointerup", "pointercancel", "pointerleave"])
    b.addEventListener(end, () => b.classList.remove("pressed"));
}
for (const b of document.querySelectorAll("button[data-winner]")) b.addEventListener("click", () => answer(b));
document.getElementById("undo").addEventListener("click", e => undo(e.currentTarget));
refresh();
setInterval(refresh, 1000);
