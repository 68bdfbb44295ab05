// The live page's own script: only what must run in the browser. The server renders every part of
// the page and pushes it over the stream (htmx's SSE extension swaps each in by name); this
// script animates the countdown, maps keys to the buttons, draws the charts, says when the
// connection is lost, and handles the page being hidden.
(function () {
  "use strict";
  const root = document.getElementById("live");
  const sid = root.dataset.sessionId;
  const view = root.dataset.view; // this page load's name: its stream and its reports carry it
  const $ = (id) => document.getElementById(id);
  const KEYS = { " ": "accept", Enter: "accept", 1: "choose-encouragement", 2: "choose-waving", 3: "choose-proposition" };
  const ui = {
    offsetMs: offsetFrom(root.dataset.serverTime), history: [], state: "connecting", connected: false, opened: false,
    sources: new WeakSet(), // the event sources whose JSON events are followed
    input: null, // "key" while a key clicks a decision's button (a click of the pointer otherwise)
    drawn: {}, // proposal id -> when this page drew it (its countdown runs from then)
  };

  function offsetFrom(serverTime) { return serverTime ? Date.parse(serverTime) - Date.now() : 0; }
  function now() { return Date.now() + ui.offsetMs; }
  function status() { const n = $("now"); return n ? n.dataset.status : ""; }
  function stepCount() { const n = $("now"); return n ? Number(n.dataset.step) : 0; }

  // -- the countdown: drains to the server's deadline -----------------------------------------

  const spoken = { id: null, marks: [] };
  function tick() {
    const card = $("pending");
    const bar = $("countdown-bar");
    if (card && bar && card.dataset.deadline) {
      const deadline = Date.parse(card.dataset.deadline);
      const total = Math.max(1, deadline - Date.parse(card.dataset.proposedAt));
      // Until the server has restarted the countdown from this page's drawing, run it from there.
      const drawn = card.dataset.shown === "true" ? null : ui.drawn[card.dataset.proposalId];
      const end = drawn ? Math.min(deadline, drawn + total) : deadline;
      const left = Math.max(0, Math.min(end - now(), total));
      bar.style.width = `${(100 * left) / total}%`;
      bar.classList.toggle("low", left / total < 0.34);
      const text = !ui.connected ? "No connection to the server: nothing you press is sent. With no page of the session connected, it pauses at its deadline instead of running the proposal."
        : left > 0 ? `${(left / 1000).toFixed(1)} s left: it runs unless you choose`
        : `Time is up: ${card.dataset.action} runs.`;
      if ($("countdown-text").textContent !== text) $("countdown-text").textContent = text;
      sayTimeLeft(card.dataset.proposalId, left / 1000, total / 1000);
    }
    requestAnimationFrame(tick);
  }

  // A screen reader hears the window with the proposal; then "3 seconds left" (and 10) only on
  // countdowns long enough for it to matter.
  function sayTimeLeft(id, left, total) {
    if (spoken.id !== id) { spoken.id = id; spoken.marks = [10, 3].filter((m) => total >= 2 * m); }
    const due = spoken.marks.filter((m) => left <= m && left > 0);
    if (due.length && ui.connected) {
      spoken.marks = spoken.marks.filter((m) => left > m);
      $("say-time").textContent = `${Math.min(...due)} seconds left`;
    }
  }

  // -- keys: Space accepts, 1 2 3 choose, wherever the focus is; U undoes the last step's learning
  // Space means Accept even on a focused button (the label says "Accept … [Space]"): a button
  // clicked before must not take the later presses. Enter still clicks a focused button, link or
  // summary. With the page's keys turned off (the option, kept in this browser), keys do what
  // they do anywhere else.

  const keysOption = $("page-keys");
  const keysKey = "sparc:page-keys";
  keysOption.checked = localStorage.getItem(keysKey) !== "0";
  keysOption.addEventListener("change", () => localStorage.setItem(keysKey, keysOption.checked ? "1" : "0"));
  const typing = (t) => t.closest("select, textarea, [contenteditable]") ||
    (t.closest("input") && !["checkbox", "radio"].includes(t.type)) || t === keysOption;

  document.addEventListener("keydown", (e) => {
    if (!keysOption.checked || e.defaultPrevented || e.altKey || e.ctrlKey || e.metaKey) return;
    const t = e.target;
    if (typing(t)) return;
    if (e.key === " " && e.repeat) { e.preventDefault(); return; }
    if (e.repeat) return;
    if (e.key === "u" || e.key === "U") {
      const undo = document.querySelector("#recent .undo");
      if (undo && ui.connected) { e.preventDefault(); undo.click(); }
      return;
    }
    const id = KEYS[e.key];
    if (!id) return;
    if (e.key === "Enter" && t.closest("button, a, summary")) return; // Enter: the focused control
    e.preventDefault(); // Space would click the focused button, or scroll the page
    const button = $(id);
    if (!button || !ui.connected) return;
    ui.input = "key";
    try { button.click(); } finally { ui.input = null; }
  });
  // A focused button is clicked by Space when the key comes up: not while the page's keys are on.
  document.addEventListener("keyup", (e) => {
    if (keysOption.checked && e.key === " " && !typing(e.target) && e.target.closest("button, summary")) e.preventDefault();
  });
  // Each decision says how it was made: a key (above) or the pointer.
  document.body.addEventListener("htmx:configRequest", (e) => {
    if (e.detail.elt.closest && e.detail.elt.closest(".decide")) e.detail.parameters.input = ui.input || "pointer";
  });

  // -- the connection ---------------------------------------------------------------------------

  function setConnection(state, text) {
    ui.state = state;
    ui.connected = state === "live";
    root.classList.toggle("offline", !ui.connected && state !== "ended");
    $("conn").className = `conn conn-${state}`;
    $("conn").textContent = text;
    for (const b of document.querySelectorAll(".decide button")) {
      if (ui.connected) b.removeAttribute("aria-disabled"); else b.setAttribute("aria-disabled", "true");
    }
  }

  const NETWORK = "Could not reach the server: that was not sent.";
  root.addEventListener("htmx:sseOpen", (e) => {
    // The first connection serves the page just rendered; after a reconnection the page is live
    // again only once the server's snapshot (its first event, "history") has been shown.
    if (ui.opened) setConnection("syncing", "Reconnected — catching up…");
    else setConnection("live", "live");
    if (document.visibilityState !== "visible") reportVisibility(); // opened in a hidden tab
    reportShown();
    ui.opened = true;
    if ($("notice").textContent === NETWORK) $("notice").textContent = "";
    const source = e.detail.source;
    if (ui.sources.has(source)) return; // the browser reconnected the same source
    ui.sources.add(source);
    source.addEventListener("history", (m) => {
      if (ui.state === "syncing") { setConnection("live", "live"); reportShown(); }
      root.dataset.synced = "true"; // the server's snapshot is on the page (its last part is this)
      const d = JSON.parse(m.data);
      ui.offsetMs = offsetFrom(d.server_time);
      ui.history = d.steps;
      draw();
    });
    source.addEventListener("point", (m) => {
      ui.history.push(JSON.parse(m.data));
      if (ui.history.length > 2000) ui.history.splice(0, ui.history.length - 2000);
      const list = $("recent");
      while (list.children.length > 30) list.lastElementChild.remove();
      draw();
    });
    source.addEventListener("stopping", () => setConnection("lost", "The server stopped — reconnecting…"));
  });
  root.addEventListener("htmx:sseMessage", reportShown);
  root.addEventListener("htmx:sseError", () => {
    if (status() === "ended") return;
    if (!$("conn").textContent.startsWith("The server stopped")) setConnection("lost", "No connection to the server — reconnecting…");
    else setConnection("lost", $("conn").textContent);
  });
  root.addEventListener("htmx:sseClose", () => { if (status() === "ended") setConnection("ended", "The session has ended."); });
  // Swapped-in buttons arrive enabled: keep them marked while there is no connection.
  document.body.addEventListener("htmx:afterSwap", () => {
    if (!ui.connected) setConnection(ui.state, $("conn").textContent);
    reportShown();
  });
  document.body.addEventListener("htmx:beforeRequest", (e) => { if (!ui.connected && e.detail.elt.closest(".decide")) e.preventDefault(); });
  document.body.addEventListener("htmx:sendError", () => { $("notice").textContent = NETWORK; });

  function draw() {
    window.SparcCharts.draw(ui.history, {
      window: 100,
      motivation_threshold: parseFloat(root.dataset.motivationThreshold),
      engagement_threshold: parseFloat(root.dataset.engagementThreshold),
    });
  }

  // -- away from the page -----------------------------------------------------------------------
  // An option per session, kept in this browser (localStorage), on unless turned off: pause the
  // session while the page is hidden (another tab, a minimised window, a locked screen). Closing
  // or reloading the page does not pause: a reload must find the countdown where it was. Either
  // way, coming back says what ran meanwhile.

  const option = $("pause-when-hidden");
  const key = `sparc:pause-when-hidden:${sid}`;
  option.checked = localStorage.getItem(key) !== "0";
  option.addEventListener("change", () => localStorage.setItem(key, option.checked ? "1" : "0"));
  let away = null;
  let leaving = false; // the page is being unloaded (pagehide comes before visibilitychange then)
  window.addEventListener("pagehide", () => { leaving = true; });
  window.addEventListener("pageshow", () => { leaving = false; });

  // -- what this page shows: visible or hidden, and when it drew each proposal ---------------------
  // The server counts a session's countdown as watched only while a page of it is open (its
  // stream) and visible; a countdown starts again when a page first draws the proposal, so the
  // person gets the whole window (docs/supervision.md).

  function reportVisibility() {
    post(`/sessions/${encodeURIComponent(sid)}/view`, { view, visible: document.visibilityState === "visible" ? "true" : "false" });
  }

  function reportShown() {
    const card = $("pending");
    if (!ui.connected || !card || !card.dataset.deadline || card.dataset.shown === "true") return;
    if (document.visibilityState !== "visible") return;
    const id = card.dataset.proposalId;
    if (!id || ui.drawn[id]) return;
    ui.drawn[id] = now();
    // After the next frame: the card is on the screen, not only in the document.
    requestAnimationFrame(() => setTimeout(() => {
      ui.drawn[id] = now();
      post(`/sessions/${encodeURIComponent(sid)}/shown`, { proposal_id: id });
    }, 0));
  }

  function post(url, body) {
    const meta = document.querySelector('meta[name="csrf-token"]');
    const headers = { "HX-Request": "true", "Content-Type": "application/x-www-form-urlencoded" };
    if (meta) headers["X-CSRF-Token"] = meta.content;
    return fetch(url, { method: "POST", headers, body: new URLSearchParams(body), keepalive: true });
  }

  document.addEventListener("visibilitychange", () => {
    if (!leaving && ui.connected) reportVisibility();
    if (document.visibilityState === "visible") reportShown();
    if (document.visibilityState === "hidden") {
      if (leaving || status() === "ended") return;
      away = { at: Date.now(), step: stepCount(), paused: false };
      if (option.checked && status() === "running") {
        away.paused = true;
        post(`/sessions/${encodeURIComponent(sid)}/control`, { verb: "pause" });
      }
    } else if (away) {
      const text = awayText(away, (Date.now() - away.at) / 1000);
      away = null;
      $("away-text").textContent = text;
      $("away").hidden = false;
    }
  });
  $("away-ok").addEventListener("click", () => { $("away").hidden = true; });

  function awayText(a, seconds) {
    const ran = ui.history.filter((s) => s.step >= a.step);
    const timedOut = ran.filter((s) => s.decision === "timed_out");
    const tally = {};
    for (const s of timedOut) tally[s.executed_action] = (tally[s.executed_action] || 0) + 1;
    const what = Object.entries(tally).map(([k, v]) => `${k} ${v}`).join(", ");
    const n = ran.length;
    let text = `You were away ${Math.round(seconds)} s: `;
    text += n === 0 ? "no step ran." : `${n} step${n === 1 ? "" : "s"} ran without you` +
      (timedOut.length ? ` (${timedOut.length} timed out, so the robot's own choice ran: ${what}).` : ".");
    if (a.paused) text += " The session paused when you left; resume it when you are ready.";
    return text;
  }

  requestAnimationFrame(tick);
})();
