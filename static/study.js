// The NASA-TLX form: a scale counts as set once the participant has touched it (moved it, clicked
// it or used a key on it); its hidden set_<scale> field then holds when, on the page's own clock
// (performance.now(): milliseconds since the page loaded), and its value shows. Sending fills the
// hidden `sent` field on that clock too; the server turns each into its own time (the time it
// received the answer, less how long before sending the scale was set), so the browser's wall
// clock is never read. The server refuses the answer while a scale is not set (app/web/study_pages.py).
function setScale(t) {
  if (!(t.matches && t.matches(".tlx input[type=range]"))) return;
  const when = document.querySelector(`input[data-set-for="${t.id}"]`);
  if (when) when.value = String(performance.now());
  t.setAttribute("aria-valuetext", t.value);
  const out = t.parentElement.querySelector("output");
  if (out) {
    out.value = t.value;
    out.classList.remove("muted");
  }
}
for (const kind of ["input", "change", "pointerup", "keyup"]) {
  document.addEventListener(kind, (e) => setScale(e.target));
}

// Sending with a scale not set: say which, here (the server refuses it the same way without this).
document.addEventListener("submit", (e) => {
  const form = e.target;
  if (!form.matches(".tlx")) return;
  const unset = [...form.querySelectorAll("input[data-set-for]")]
    .filter((i) => !i.value)
    .map((i) => document.querySelector(`label[for="${i.dataset.setFor}"] b`).textContent);
  if (!unset.length) {
    form.querySelector("input[data-sent]").value = String(performance.now());
    return;
  }
  e.preventDefault();
  const problem = form.querySelector("#tlx-problem");
  problem.textContent = `Set every scale yourself: ${unset.join(", ")} ${unset.length === 1 ? "is" : "are"} not set yet`;
  problem.hidden = false;
});

// A researcher's form that asks first (withdrawing a participant): data-confirm is the question.
document.addEventListener("submit", (e) => {
  const ask = e.target.dataset && e.target.dataset.confirm;
  if (ask && !window.confirm(ask)) e.preventDefault();
});
