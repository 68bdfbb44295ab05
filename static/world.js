// What the live page and the observer page share for a real session (docs/robots.md): the
// emergency stop's key, Escape, wherever the focus is and whatever the page's Keys option says
// (a safety control is never turned off), and "how long ago" under the child's last observation.
(function () {
  "use strict";
  document.addEventListener("keydown", (e) => {
    if (e.key !== "Escape" || e.repeat || e.altKey || e.ctrlKey || e.metaKey) return;
    const stop = document.getElementById("emergency-stop");
    if (!stop) return; // an ended session has none
    e.preventDefault();
    stop.click();
  }, true);

  function ago() {
    for (const el of document.querySelectorAll("[data-ago]")) {
      const s = Math.max(0, Math.round((Date.now() - Date.parse(el.dataset.ago)) / 1000));
      const text = `(${s < 90 ? `${s} s` : `${Math.round(s / 60)} min`} ago)`;
      if (el.textContent !== text) el.textContent = text;
    }
  }
  ago();
  setInterval(ago, 1000);
})();
