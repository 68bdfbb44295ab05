// The observer page's own script: the sliders' values, their keys, sending (a second after the
// last change, at once for Send and "Mark outcome"), and the connection line. The server renders
// the rest and pushes it over the page's stream.
(function () {
  "use strict";
  const root = document.getElementById("observe");
  const sid = root.dataset.sessionId;
  const nudge = parseFloat(root.dataset.nudge) || 0.1;
  const $ = (id) => document.getElementById(id);
  const sliders = [...document.querySelectorAll("#observation input[type=range]")];
  const keys = {};
  for (const s of sliders) { keys[s.dataset.up] = [s, 1]; keys[s.dataset.down] = [s, -1]; }
  let timer = null;

  function shown(s) { $(`o-${s.name}`).textContent = Number(s.value).toFixed(2); }
  function set(s, v) { s.value = String(Math.min(1, Math.max(0, Math.round(v * 100) / 100))); shown(s); }
  function later() { clearTimeout(timer); timer = setTimeout(send, 1000); }

  async function send() {
    clearTimeout(timer);
    timer = null;
    const body = new URLSearchParams();
    for (const s of sliders) body.set(s.name, s.value);
    try {
      const r = await fetch(`/sessions/${encodeURIComponent(sid)}/observe`, {
        method: "POST", body, headers: { "HX-Request": "true", "Content-Type": "application/x-www-form-urlencoded" },
      });
      const text = await r.text();
      $("notice").textContent = r.ok ? "" : text;
      root.dataset.sent = String(Number(root.dataset.sent || 0) + (r.ok ? 1 : 0));
    } catch (err) {
      $("notice").textContent = "Could not reach the server: that was not sent.";
    }
  }

  for (const s of sliders) s.addEventListener("input", () => { shown(s); later(); });
  $("observation").addEventListener("submit", (e) => { e.preventDefault(); send(); });
  $("mark-right").addEventListener("click", () => { const p = sliders[0]; set(p, Number(p.value) + nudge); send(); });
  $("mark-wrong").addEventListener("click", () => { const p = sliders[0]; set(p, Number(p.value) - nudge); send(); });

  document.addEventListener("keydown", (e) => {
    if (e.defaultPrevented || e.repeat || e.altKey || e.ctrlKey || e.metaKey) return;
    const t = e.target;
    if (t.closest("textarea, select, [contenteditable]") || (t.closest("input") && t.type !== "range")) return;
    const hit = keys[e.key.toLowerCase()];
    if (!hit) return;
    e.preventDefault();
    set(hit[0], Number(hit[0].value) + hit[1] * nudge);
    later();
  });

  function conn(state, text) { $("conn").className = `conn conn-${state}`; $("conn").textContent = text; }
  root.addEventListener("htmx:sseOpen", () => conn("live", "live"));
  root.addEventListener("htmx:sseError", () => conn("lost", "No connection to the server — reconnecting…"));
  root.addEventListener("htmx:sseClose", () => conn("ended", "The session has ended."));
})();
