/* Sets the theme before first paint: the remembered choice, else the system preference. */
(function () {
  var theme = null;
  try { theme = localStorage.getItem("pidlab.theme"); } catch { /* storage blocked */ }
  if (theme !== "light" && theme !== "dark") {
    theme = window.matchMedia && window.matchMedia("(prefers-color-scheme: dark)").matches ? "dark" : "light";
  }
  document.documentElement.dataset.theme = theme;
})();
