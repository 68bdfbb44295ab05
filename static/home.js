// Home page: show the threshold inputs only for a custom child.
(function () {
  "use strict";
  const profile = document.getElementById("profile");
  const custom = document.getElementById("custom-thresholds");
  if (!profile || !custom) return;
  const sync = () => { custom.hidden = profile.value !== "custom"; };
  profile.addEventListener("change", sync);
  sync();
})();
