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
    // The hidden MathML copy is what a screen reader reads: once unticked it stayed off on every page.
    if ("assistiveMml" in settings) settings.assistiveMml = true;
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
        // A Tab stop for scrolling only: a role and a name say what it is (it was a nameless "generic").
        math.setAttribute("role", "group");
        math.setAttribute("aria-label", "formula, scrolls sideways");
      } else if (!scrolls && math.dataset.a11yScroll) {
        math.removeAttribute("tabindex");
        math.removeAttribute("role");
        math.removeAttribute("aria-label");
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
    // "Include Hidden MathML" stays on (screen readers read that copy), as the explorer stays off.
    var hidden = menu.menu.findID("Accessibility", "AssistiveMml");
    if (hidden && hidden.disable) hidden.disable();
    if (menu.settings && menu.settings.assistiveMml === false) menu.settings.assistiveMml = true;
  }

  /* A keyboard route to MathJax's menu (WCAG 2.1.1). Shift+F10 opens it on a focused formula, but
   * formulas are not Tab stops, so most pages had no way in but a right click. The article header gets
   * a "Math settings" button on every page with a formula: it opens the same menu, with the focus in
   * it; Escape closes it and the focus returns to the button.
   */
  function mathSettingsButton() {
    var doc = window.MathJax && MathJax.startup && MathJax.startup.document;
    var menu = doc && doc.menu && doc.menu.menu;
    var header = document.querySelector(".article-header-buttons");
    if (!menu || !header || !document.querySelector("mjx-container")) return;
    if (document.getElementById("a11y-math-settings")) return;
    var button = document.createElement("button");
    button.type = "button";
    button.id = "a11y-math-settings";
    button.className = "btn btn-sm pst-navbar-icon a11y-math-settings";
    button.setAttribute("aria-haspopup", "menu");
    button.innerHTML = '<span class="a11y-math-settings__text">Math settings</span>';
    button.addEventListener("click", function () {
      // MathJax's menu posts only for a formula (its "Show Math As" and "Copy" items need one): the
      // page's first formula. The settings are the same for every formula of the book.
      if (!menu.mathItem) {
        for (var item of doc.math) {
          menu.mathItem = item;
          break;
        }
      }
      if (!menu.mathItem) return;
      // MathJax gives the focus back to the formula its menu came from (its store's "active" one,
      // which must be a formula): that formula here, then a11y.js moves the focus to the button.
      try {
        if (menu.store && menu.mathItem.typesetRoot) menu.store.active = menu.mathItem.typesetRoot;
      } catch (err) {
        /* an older menu store: the button takes the focus back below all the same */
      }
      var unpost = menu.unpost;
      menu.unpost = function () {
        try {
          unpost.apply(menu, arguments);
        } finally {
          menu.unpost = unpost;
          window.setTimeout(function () {
            button.focus();
          }, 0);
        }
      };
      menu.post(button); // placed at the button, which MathJax then treats as the menu's anchor
      window.setTimeout(function () {
        var first = document.querySelector(".CtxtMenu_Menu .CtxtMenu_MenuItem");
        if (first && !first.contains(document.activeElement)) first.focus();
      }, 0);
    });
    header.insertBefore(button, header.firstChild);
  }

  function afterTypesetting() {
    lockMathJaxMenu();
    scrollableFormulasFocusable();
    whenReady(mathSettingsButton);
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
    // The brand item only: the block also holds the search button and the theme's own nav "Main"
    // (a navigation inside a navigation).
    var start = document.querySelector(".sidebar-primary-items__start");
    var brand = start && (start.querySelector(".navbar-brand") || start.querySelector("a"));
    var item = brand && (brand.closest(".sidebar-primary-item") || brand);
    if (item && !item.getAttribute("role")) {
      item.setAttribute("role", "navigation");
      item.setAttribute("aria-label", "Book");
    }
  }

  /* 5. Solution toggles (sphinx-togglebutton) show "Click to show" / "Click to hide" (CSS-drawn from
   * data-toggle-hint) but were all named "Toggle hidden content" (WCAG 2.5.3, 2.4.6): the name is the
   * hint shown plus the solution's title, e.g. "Click to show: Solution to Exercise 13.1", and follows
   * the hint when the toggle opens or closes.
   */
  function nameToggleButton(button) {
    var title = button.closest(".admonition-title");
    var text = title ? title.textContent.replace(/\s+/g, " ").trim() : "";
    var hint = button.dataset.toggleHint || "";
    var name = text ? hint + ": " + text : hint;
    if (name && button.getAttribute("aria-label") !== name) button.setAttribute("aria-label", name);
  }

  function nameToggleButtons() {
    var observer = new MutationObserver(function (records) {
      records.forEach(function (record) {
        nameToggleButton(record.target);
      });
    });
    document.querySelectorAll("button.toggle-button").forEach(function (button) {
      if (button.dataset.a11yNamed) return;
      button.dataset.a11yNamed = "1";
      nameToggleButton(button);
      observer.observe(button, { attributes: true, attributeFilter: ["data-toggle-hint"] });
    });
  }

  /* 6. The colour-mode button's name: "Color mode" and the mode that is on, e.g. "Color mode Light"
   * (the three icons' titles were all counted: "Color mode Light Dark System Settings"). The icons are
   * hidden from assistive technology; the name follows html[data-mode].
   */
  var MODE_NAMES = { light: "Light", dark: "Dark", auto: "System Settings" };

  function nameModeSwitch() {
    var buttons = document.querySelectorAll(".theme-switch-button");
    function update() {
      var mode = document.documentElement.dataset.mode || "auto";
      buttons.forEach(function (button) {
        button.querySelectorAll(".theme-switch, svg").forEach(function (icon) {
          icon.setAttribute("aria-hidden", "true");
        });
        button.setAttribute("aria-label", "Color mode " + (MODE_NAMES[mode] || mode));
      });
    }
    update();
    new MutationObserver(update).observe(document.documentElement, {
      attributes: true,
      attributeFilter: ["data-mode"],
    });
    window.addEventListener("load", update); // fontawesome swaps the <i> for <svg> after this script
  }

  /* 7. Names and states: the current page's link in the chapter list is aria-current="page"; the
   * sidebars shown as dialogs on a phone have names; Previous/Next is a navigation landmark; the
   * search page's summary is announced (role="status"); the Ctrl+K search dialog has a name.
   */
  function namesAndStates() {
    document.querySelectorAll(".bd-sidenav a.current.reference, .bd-sidenav li.current.active > a").forEach(
      function (link) {
        if (link.closest("li.current.active") && link.parentElement.classList.contains("active")) {
          link.setAttribute("aria-current", "page");
        }
      }
    );
    [
      ["#pst-primary-sidebar-modal", "Chapters"],
      ["#pst-secondary-sidebar-modal", "On this page"],
      ["#pst-search-dialog", "Search this book"],
    ].forEach(function (pair) {
      var dialog = document.querySelector(pair[0]);
      if (dialog && !dialog.getAttribute("aria-label")) dialog.setAttribute("aria-label", pair[1]);
    });
    var prevNext = document.querySelector(".prev-next-area");
    if (prevNext && !prevNext.closest("nav") && !prevNext.getAttribute("role")) {
      prevNext.setAttribute("role", "navigation");
      prevNext.setAttribute("aria-label", "Previous and next page");
    }
    var summary = document.querySelector("#search-results");
    if (summary && !summary.getAttribute("role")) summary.setAttribute("role", "status");
    // The sidebar toggles say whether their sidebar is open (the dialogs they open on a phone).
    [
      ["primary-toggle", "pst-primary-sidebar-modal"],
      ["secondary-toggle", "pst-secondary-sidebar-modal"],
    ].forEach(function (pair) {
      var dialog = document.getElementById(pair[1]);
      if (!dialog) return;
      var toggles = document.querySelectorAll("." + pair[0]);
      function update() {
        toggles.forEach(function (toggle) {
          toggle.setAttribute("aria-expanded", dialog.open ? "true" : "false");
        });
      }
      update();
      new MutationObserver(update).observe(dialog, { attributes: true, attributeFilter: ["open"] });
    });
    // sphinx-exercise gives every exercise and solution body the same id ("exercise-content",
    // "solution-content": 6 of each on chapter 13); nothing refers to them, and ids must be unique.
    var seen = {};
    document.querySelectorAll("#exercise-content, #solution-content").forEach(function (el) {
      seen[el.id] = (seen[el.id] || 0) + 1;
      if (seen[el.id] > 1) el.id = el.id + "-" + seen[el.id];
    });
  }

  whenReady(function () {
    forwardSidebarToggles();
    keepFocusOnModeSwitch();
    sidebarBrandInLandmark();
    nameModeSwitch();
    namesAndStates();
    nameToggleButtons();
    window.setTimeout(nameToggleButtons, 0); // sphinx-togglebutton adds its buttons when the DOM is ready too
    window.addEventListener("load", nameToggleButtons);
  });
})();
