// Review page: fetch every step and draw the charts.
(function () {
  "use strict";
  const root = document.getElementById("review");
  const sid = root.dataset.sessionId;
  const opts = {
    window: 1e9,
    motivation_threshold: parseFloat(root.dataset.motivationThreshold),
    engagement_threshold: parseFloat(root.dataset.engagementThreshold),
  };
  fetch(`/api/sessions/${encodeURIComponent(sid)}/steps`)
    .then((r) => r.json())
    .then((steps) => window.SparcCharts.draw(steps, opts));
})();
