/* Keyboard, phone and screen-reader fixes for the book's theme stack (sphinx-book-theme 1.3.0 on
 * pydata-sphinx-theme 0.17.1, MathJax 3.2.2). Jupyter Book adds every .js file of book/_static to
 * every page; this one runs in <head>, after the page's MathJax configuration and before MathJax.
 * book/browser_check.py checks each point in Chromium.
 */
(function () {
  "use strict";

  /* 1. MathJax's explorer (speech) stays off, and cannot be turned on.
   * From file:// the explorer's speech engine cannot load its rules (_static/mathjax/sre/mathmaps/*.json
   * by XMLHttpRequest, which Chromium blocks for file:// pages), and MathJax then typesets no formula
   * at all. MathJax keeps the menu's settings in localStorage and reads them back on every page, so
   * one click broke the whole book until the reader cleared the site's data. Here a stored
   * "explorer" (and "collapsible", which loads the same engine) is switched back off before MathJax
   * reads it, and the two menu items are disabled once the menu exists. Formulas are not Tab stops
   * (inTabOrder: false in book/_config.yml) unless the reader turns "Include in Tab Order" on; the
   * hidden MathML copy that screen readers read (assistiveMml) stays on.
   */
  var MENU_STORAGE = "MathJax-Menu-Settings";
  var NEEDS_SPEECH_ENGINE = ["explorer", "collapsible", "autocollapse"];

  function sanitizeStoredMathJaxSettings() {
    var raw;
    try {
      raw = window.localStorage.getItem(MENU_STORAGE);
    } catch (err) {
      return; // storage blocked: MathJax cannot read it either
    }
    if (raw === null) return;
    var settings;
    try {
      settings = JSON.parse(raw);
    } catch (err) {
      settings = null;
    }
    if (!settings || typeof settings !== "object" || Array.isArray(settings)) {
      window.localStorage.removeItem(MENU_STORAGE);
      return;
    }
    NEEDS_SPEECH_ENGINE.forEach(function (name) {
      if (name in settings) settings[name] = false;
    });
    window.localStorage.setItem(MENU_STORAGE, JSON.stringify(settings));
  }

  /* A display formula wider than its column scrolls sideways (on a phone, many do). Out of the Tab
   * order, a keyboard could not scroll it (WCAG 2.1.1; axe: scrollable-region-focusable): such a
   * formula, and only such a one, is a Tab stop; the check runs again when the window's size changes.
   */
  function scrollableFormulasFocusable() {
    document.querySelectorAll('mjx-container[display="true"]').forEach(function (math) {
      var scrolls = math.scrollWidth > math.clientWidth + 1;
      if (scrolls && math.getAttribute("tabindex") !== "0") {
        math.setAttribute("tabindex", "0");
        math.dataset.a11yScroll = "1";
      } else if (!scrolls && math.dataset.a11yScroll) {
        math.removeAttribute("tabindex");
        delete math.dataset.a11yScroll;
      }
    });
  }

  function lockMathJaxMenu() {
    var doc = window.MathJax && MathJax.startup && MathJax.startup.document;
    var menu = doc && doc.menu;
    if (!menu || !menu.menu) return;
    ["Activate", "Collapsible"].forEach(function (id) {
      var item = menu.menu.findID("Accessibility", id);
      if (item && item.disable) item.disable();
    });
    // Whatever reaches them (a script, a stale menu), these two cannot load the speech engine.
    menu.setExplorer = function () {};
    menu.setCollapsible = function () {};
    NEEDS_SPEECH_ENGINE.forEach(function (name) {
      if (menu.settings && menu.settings[name]) menu.settings[name] = false;
    });
  }

  function afterTypesetting() {
    lockMathJaxMenu();
    scrollableFormulasFocusable();
    window.addEventListener("resize", scrollableFormulasFocusable);
  }

  sanitizeStoredMathJaxSettings();
  if (window.MathJax && !window.MathJax.version) {
    // The configuration object: run after MathJax has made its document (and menu).
    var startup = (window.MathJax.startup = window.MathJax.startup || {});
    var ready = startup.ready;
    startup.ready = function () {
      if (ready) ready();
      else MathJax.startup.defaultReady();
      lockMathJaxMenu();
      MathJax.startup.promise.then(afterTypesetting);
    };
  } else if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    MathJax.startup.promise.then(afterTypesetting);
  }

  function whenReady(callback) {
    if (document.readyState !== "loading") callback();
    else document.addEventListener("DOMContentLoaded", callback);
  }

  /* 2. The visible sidebar toggles open the sidebars (pydata-sphinx-theme #2451, sphinx-book-theme
   * #988). Both themes' scripts listen on document.querySelector(".primary-toggle") and
   * (".secondary-toggle"): the first such button on the page, which is pydata-sphinx-theme's own,
   * hidden in sphinx-book-theme's layout. The buttons a reader sees (in the article header) had no
   * listener, so on a phone neither the chapter list nor the page's contents could be opened. A
   * click on any other toggle of the same kind is passed on to the first one.
   */
  function forwardSidebarToggles() {
    ["primary-toggle", "secondary-toggle"].forEach(function (kind) {
      var toggles = document.querySelectorAll("." + kind);
      var listened = toggles[0];
      Array.prototype.slice.call(toggles, 1).forEach(function (toggle) {
        toggle.addEventListener("click", function (event) {
          event.preventDefault();
          listened.click();
        });
      });
    });
  }

  /* 3. The colour-mode button keeps the keyboard focus. sphinx-book-theme blurs it on every click (to
   * drop its tooltip), so Enter or Space sent the focus to <body>; a keyboard click (detail 0) gets
   * it back.
   */
  function keepFocusOnModeSwitch() {
    document.querySelectorAll(".theme-switch-button").forEach(function (button) {
      button.addEventListener("click", function (event) {
        if (event.detail === 0) {
          window.setTimeout(function () {
            button.focus();
          }, 0);
        }
      });
    });
  }

  /* 4. The sidebar's first block (the book's title, a link to its first page) lies outside every
   * landmark (axe: region): it joins the navigation it introduces.
   */
  function sidebarBrandInLandmark() {
    var start = document.querySelector(".sidebar-primary-items__start");
    if (start && !start.getAttribute("role")) {
      start.setAttribute("role", "navigation");
      start.setAttribute("aria-label", "Book");
    }
  }

  whenReady(function () {
    forwardSidebarToggles();
    keepFocusOnModeSwitch();
    sidebarBrandInLandmark();
  });
})();
