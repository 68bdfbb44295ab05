// Live supervision: one EventSource per page; the first event is a full snapshot.
(function () {
  "use strict";
  const ACTIONS = ["encouragement", "waving", "proposition"];
  const STATES = ["performance", "engagement", "motivation"];
  const root = document.getElementById("live");
  const sid = root.dataset.sessionId;
  const api = `/api/sessions/${encodeURIComponent(sid)}`;
  const $ = (id) => document.getElementById(id);
  const chartOpts = {
    window: 100,
    motivation_threshold: parseFloat(root.dataset.motivationThreshold),
    engagement_threshold: parseFloat(root.dataset.engagementThreshold),
  };

  const ui = {
    session: null, proposal: null, history: [], offsetMs: 0, busy: false, source: null,
  };

  // -- rendering -------------------------------------------------------------------------------

  function fmt(x, d) { return Number(x).toFixed(d == null ? 2 : d); }

  function renderGauges(state) {
    for (const name of STATES) {
      const g = root.querySelector(`.gauge[data-state="${name}"]`);
      if (!g || !state) continue;
      g.querySelector(".gauge-fill").style.width = `${Math.max(0, Math.min(1, state[name])) * 100}%`;
      g.querySelector(".gauge-value").textContent = fmt(state[name]);
    }
  }

  function renderSession(s) {
    ui.session = s;
    $("status").textContent = s.status;
    $("status").className = `pill pill-${s.status}`;
    $("step-count").textContent = s.step;
    $("interventions").textContent = s.interventions;
    $("pause").hidden = s.status !== "running";
    $("resume").hidden = s.status !== "paused";
    $("end").disabled = s.status === "ended";
    if (s.status === "ended") {
      $("pause").hidden = true; $("resume").hidden = true;
      if (ui.source) ui.source.close();
      setConn("ended");
      $("notice").innerHTML = "";
      const a = document.createElement("a");
      a.href = `/sessions/${encodeURIComponent(sid)}/review`;
      a.textContent = "The session has ended: open the review";
      $("notice").appendChild(a);
    }
  }

  function renderProposal(p) {
    ui.proposal = p;
    const card = $("proposal");
    const label = $("proposed-action");
    const running = ui.session && ui.session.status === "running";
    const buttons = card.querySelectorAll("button");
    buttons.forEach((b) => { b.disabled = !p || !running || ui.busy; b.classList.remove("chosen"); });
    if (!p || !running) {
      label.textContent = ui.session && ui.session.status === "paused" ? "paused" : (ui.session && ui.session.status === "ended" ? "ended" : "…");
      label.dataset.action = "";
      label.classList.add("idle");
      $("proposal-step").textContent = "";
      $("countdown-text").textContent = ui.session && ui.session.status === "paused" ? "Paused: resume to restart the countdown." : "";
      $("countdown-bar").style.width = "0%";
      card.dataset.proposalId = "";
      card.dataset.deadline = "";
      return;
    }
    card.dataset.proposalId = p.proposal_id;
    card.dataset.deadline = p.deadline || "";
    label.classList.remove("idle");
    label.textContent = p.action;
    label.dataset.action = p.action;
    $("proposal-step").textContent = `· step ${p.step}`;
    for (const a of ACTIONS) {
      const row = root.querySelector(`.score[data-action="${a}"]`);
      const v = p.scores[a];
      row.querySelector(".score-fill").style.width = `${((Math.max(-1, Math.min(1, v)) + 1) / 2) * 100}%`;
      row.querySelector(".score-value").textContent = fmt(v);
    }
    $("confidence").textContent = `${Math.round(p.confidence * 100)}%`;
    renderGauges(p.state);
  }

  function verdict(step) {
    if (step.decision === "accepted") return `Accepted: ${step.executed_action} ran.`;
    if (step.decision === "overridden") return `You chose ${step.executed_action} instead of ${step.proposed_action}.`;
    if (step.decision === "timed_out") return `No response in time: the proposed ${step.executed_action} ran.`;
    return `${step.executed_action} ran.`;
  }

  function addRecent(step) {
    const li = document.createElement("li");
    if (step.intervened) li.className = "intervened";
    const left = document.createElement("span");
    left.textContent = `#${step.step} ${step.decision.replace("_", " ")}`;
    const right = document.createElement("span");
    right.textContent = step.intervened ? `${step.proposed_action} → ${step.executed_action}` : step.executed_action;
    li.append(left, right);
    const list = $("recent");
    list.prepend(li);
    while (list.children.length > 30) list.lastChild.remove();
  }

  function renderFeedback(step) {
    const box = $("feedback");
    box.replaceChildren();
    const v = document.createElement("p");
    v.className = `verdict ${step.decision}`;
    v.textContent = `Step ${step.step}. ${verdict(step)}`;
    box.appendChild(v);
    const deltas = document.createElement("div");
    deltas.className = "deltas";
    for (const name of STATES) {
      const d = step.state_after[name] - step.state[name];
      const span = document.createElement("span");
      span.className = d > 0.0005 ? "up" : (d < -0.0005 ? "down" : "");
      span.textContent = `${name} ${d >= 0 ? "+" : "−"}${fmt(Math.abs(d))}`;
      deltas.appendChild(span);
    }
    box.appendChild(deltas);
  }

  function addStep(step) {
    const last = ui.history[ui.history.length - 1];
    if (last && step.step <= last.step) return false; // already have it (the POST answer and the event)
    ui.history.push(step);
    if (ui.history.length > 2000) ui.history.splice(0, ui.history.length - 2000);
    renderFeedback(step);
    addRecent(step);
    renderGauges(step.state_after);
    window.SparcCharts.draw(ui.history, chartOpts);
    return true;
  }

  // -- the countdown ---------------------------------------------------------------------------

  function tick() {
    const p = ui.proposal;
    const running = ui.session && ui.session.status === "running";
    if (p && running) {
      const bar = $("countdown-bar");
      if (p.deadline) {
        const left = (Date.parse(p.deadline) - (Date.now() + ui.offsetMs)) / 1000;
        const total = p.countdown_s || Math.max(0.001, (Date.parse(p.deadline) - Date.parse(p.proposed_at)) / 1000);
        const frac = Math.max(0, Math.min(1, left / total));
        bar.style.width = `${frac * 100}%`;
        bar.classList.toggle("low", frac < 0.34);
        $("countdown-text").textContent = left > 0
          ? `${fmt(left, 1)} s left — it runs unless you choose`
          : "running the proposal…";
      } else {
        bar.style.width = "100%";
        bar.classList.remove("low");
        $("countdown-text").textContent = "No countdown: the robot waits for your decision.";
      }
    }
    requestAnimationFrame(tick);
  }

  // -- decisions -------------------------------------------------------------------------------

  async function decide(action, button) {
    const p = ui.proposal;
    if (!p || ui.busy || !ui.session || ui.session.status !== "running") return;
    ui.busy = true;
    if (button) { button.classList.add("chosen"); button.blur(); }
    $("proposal").querySelectorAll("button").forEach((b) => { b.disabled = true; });
    try {
      const r = await fetch(`${api}/decisions`, {
        method: "POST",
        headers: { "content-type": "application/json" },
        body: JSON.stringify({ proposal_id: p.proposal_id, action }),
      });
      const body = await r.json();
      if (r.ok) {
        $("notice").textContent = "";
        addStep(body);
        if (body.next_proposal && (!ui.proposal || ui.proposal.step <= body.step)) renderProposal(body.next_proposal);
      } else {
        $("notice").textContent = typeof body.detail === "string" ? body.detail : "That decision was refused.";
      }
    } catch (err) {
      $("notice").textContent = "Could not reach the server; the proposal may still run when its time is up.";
    } finally {
      ui.busy = false;
      renderProposal(ui.proposal);
    }
  }

  root.querySelector("#accept").addEventListener("click", (e) => decide(null, e.currentTarget));
  root.querySelectorAll(".override").forEach((b) => b.addEventListener("click", (e) => decide(b.dataset.action, e.currentTarget)));
  document.addEventListener("keydown", (e) => {
    const t = e.target;
    if (t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.tagName === "SELECT" || t.isContentEditable)) return;
    if (e.altKey || e.ctrlKey || e.metaKey) return;
    if (e.key === " " || e.key === "Enter") {
      if (t && t.tagName === "BUTTON" && t.id !== "accept") return; // a focused button handles its own key
      e.preventDefault();
      decide(null, $("accept"));
    } else if (["1", "2", "3"].includes(e.key)) {
      e.preventDefault();
      const a = ACTIONS[Number(e.key) - 1];
      decide(a, root.querySelector(`.override[data-action="${a}"]`));
    }
  });

  async function control(verb) {
    const r = await fetch(`${api}/${verb}`, { method: "POST" });
    const body = await r.json();
    if (r.ok) renderSession(body); else $("notice").textContent = body.detail;
  }
  $("pause").addEventListener("click", () => control("pause"));
  $("resume").addEventListener("click", () => control("resume"));
  $("end").addEventListener("click", () => { if (confirm("End this session? It cannot be resumed.")) control("end"); });

  // -- the stream ------------------------------------------------------------------------------

  function setConn(state) {
    const c = $("conn");
    c.className = `conn ${state === "live" ? "ok" : state === "ended" ? "" : "lost"}`;
    c.textContent = state === "live" ? "live" : state === "ended" ? "" : "reconnecting…";
  }

  function connect() {
    const source = new EventSource(`${api}/events`);
    ui.source = source;
    source.addEventListener("open", () => setConn("live"));
    source.addEventListener("error", () => { if (!ui.session || ui.session.status !== "ended") setConn("lost"); });
    source.addEventListener("snapshot", (e) => {
      const d = JSON.parse(e.data);
      ui.offsetMs = Date.parse(d.server_time) - Date.now();
      ui.history = d.history;
      renderSession(d.session);
      renderProposal(d.proposal);
      const last = d.history[d.history.length - 1];
      $("recent").replaceChildren();
      d.history.slice(-30).forEach(addRecent);
      if (last) renderFeedback(last);
      if (!d.proposal && last) renderGauges(last.state_after);
      window.SparcCharts.draw(ui.history, chartOpts);
      setConn("live");
    });
    source.addEventListener("step", (e) => {
      const d = JSON.parse(e.data);
      addStep(d.step);
      renderSession(d.session);
    });
    source.addEventListener("proposal", (e) => {
      const d = JSON.parse(e.data);
      if (!ui.proposal || d.proposal.step >= ui.proposal.step) renderProposal(d.proposal);
    });
    source.addEventListener("status", (e) => {
      renderSession(JSON.parse(e.data).session);
      renderProposal(ui.proposal);
    });
  }

  connect();
  requestAnimationFrame(tick);
})();
