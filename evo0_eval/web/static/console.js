// The console's only script (no inline script: the CSP forbids it). Timer, stage order,
// keyboard shortcuts and double-submit protection; every page works without it too.
(function () {
  "use strict";
  var clock = document.getElementById("clock");
  var stop = document.getElementById("stop");
  var duration = document.getElementById("duration_s");
  var timer = null;

  function elapsed() {
    return Math.max(0, (Date.now() - Date.parse(clock.dataset.started)) / 1000);
  }
  function show(s) {
    var m = Math.floor(s / 60), r = Math.floor(s % 60);
    clock.textContent = m + ":" + (r < 10 ? "0" : "") + r;
  }
  if (clock) {
    show(elapsed());
    timer = setInterval(function () { show(elapsed()); }, 250);
  }
  function stopTimer() {
    if (!clock || timer === null) return;
    clearInterval(timer);
    timer = null;
    var s = elapsed();
    show(s);
    if (duration) duration.value = s.toFixed(3);
    if (stop) { stop.textContent = "Stopped"; stop.disabled = true; }
  }
  if (stop) stop.addEventListener("click", stopTimer);

  // Stages in order: after a failed stage the later ones are recorded n without asking.
  var stages = Array.prototype.slice.call(document.querySelectorAll("fieldset.stage"));
  function applyStages() {
    var failed = false;
    stages.forEach(function (fs) {
      fs.classList.toggle("off", failed);
      fs.querySelectorAll("input").forEach(function (i) { i.disabled = failed; });
      var no = fs.querySelector("input[value=n]");
      if (!failed && no && no.checked) failed = true;
    });
  }
  stages.forEach(function (fs) { fs.addEventListener("change", applyStages); });
  applyStages();

  var score = document.getElementById("score-form");

  // The thumb bar is fixed over the page's bottom: the page keeps its height free below the
  // last card, so nothing scrolls out of reach under it (console.css reads --thumb).
  var thumb = document.getElementById("thumb");
  function roomForThumb() {
    document.documentElement.style.setProperty("--thumb", thumb.offsetHeight + "px");
  }
  if (thumb) {
    roomForThumb();
    if (window.ResizeObserver) new ResizeObserver(roomForThumb).observe(thumb);
    else window.addEventListener("resize", roomForThumb);
  }

  // A reload keeps the unsaved answer: the form's answers (never the page's text, so no
  // policy name) are kept in sessionStorage, keyed by campaign and trial, restored on load
  // and dropped once submitted (the server echoes a refused one).
  var unsavedKey = score
    ? "evo0-unsaved-" + score.dataset.campaign + "-" + score.dataset.trial : null;
  function answerFields() {
    return Array.prototype.filter.call(score.elements, function (el) {
      return el.name && el.type !== "hidden" && el.tagName !== "BUTTON";
    });
  }
  function keepUnsaved() {
    var kept = answerFields().map(function (el) {
      var box = el.type === "radio" || el.type === "checkbox";
      return [el.name, el.value, box ? el.checked : null];
    });
    try { sessionStorage.setItem(unsavedKey, JSON.stringify(kept)); } catch (e) { /* private mode */ }
  }
  function restoreUnsaved() {
    var kept = null;
    try { kept = JSON.parse(sessionStorage.getItem(unsavedKey) || "null"); } catch (e) { kept = null; }
    if (!kept || document.getElementById("error")) return;  // a refused save shows its own
    var fields = answerFields();
    kept.forEach(function (k) {
      fields.forEach(function (el) {
        if (el.name !== k[0]) return;
        if (k[2] === null) el.value = k[1];
        else if (el.value === k[1]) el.checked = k[2];
      });
    });
    applyStages();
  }
  if (score) {
    restoreUnsaved();
    score.addEventListener("change", keepUnsaved);
    score.addEventListener("input", keepUnsaved);
  }

  if (score) score.addEventListener("submit", function () {
    try { sessionStorage.removeItem(unsavedKey); } catch (e) { /* private mode */ }
    if (timer !== null) stopTimer();
    var b = document.getElementById("save");
    setTimeout(function () { if (b) b.disabled = true; }, 0);  // a double tap posts once
  });

  function pick(name, value) {
    var el = document.querySelector("input[name='" + name + "'][value='" + value + "']");
    if (el && !el.disabled) { el.checked = true; el.dispatchEvent(new Event("change", {bubbles: true})); }
    return !!el;
  }
  function firstOpenStage() {
    for (var i = 0; i < stages.length; i++) {
      if (!stages[i].classList.contains("off") && !stages[i].querySelector("input:checked")) return stages[i];
    }
    return null;
  }
  document.addEventListener("keydown", function (e) {
    var t = e.target;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if (t && (t.tagName === "TEXTAREA" || (t.tagName === "INPUT" && t.type === "text"))) return;
    var k = e.key.toLowerCase();
    var startForm = document.getElementById("start-form");
    if (k === "s") { if (startForm) startForm.requestSubmit(); else stopTimer(); e.preventDefault(); return; }
    if (k === "u") { var u = document.getElementById("undo-form"); if (u) u.requestSubmit(); e.preventDefault(); return; }
    if (k === "i") { var r = document.getElementById("reason"); if (r) { r.focus(); e.preventDefault(); } return; }
    if (k === "y" || k === "n") {
      if (!pick("success", k)) { var fs = firstOpenStage(); if (fs) pick(fs.querySelector("input").name, k); }
      e.preventDefault(); return;
    }
    if (/^[0-9]$/.test(k)) { pick("score", k); e.preventDefault(); return; }
    if (k === "enter" && score && (t === document.body || (t.form === score && t.tagName === "INPUT"))) {
      score.requestSubmit(); e.preventDefault();
    }
  });
})();
