# Jupyter Book 1.x configuration for "REINFORCE from the ground up".
# Build (warnings are errors):  jupyter-book clean book/ && jupyter-book build book/ -W -n --keep-going
# Everything the pages need is bundled locally: the book must render offline.
title: "REINFORCE from the ground up"
author: "reinforce-edu"
copyright: "2026"
logo: ""
exclude_patterns: [_build, Thumbs.db, .DS_Store, "**.ipynb_checkpoints"]
# Only pages listed in _toc.yml are built; a stray file is not an (unlisted) page.
only_build_toc_files: true

#######################################################################################
# Execution: every code cell runs at build time; a cell that raises fails the build.
# (Without raise_on_error the traceback only goes to _build/html/reports and the build passes.)
# A cell that is meant to raise needs the tag `raises-exception`.
execute:
  execute_notebooks: cache      # re-run a page only when its code changed (cache in _build/.jupyter_cache)
  timeout: 300                  # seconds per cell
  allow_errors: false
  raise_on_error: true
  show_tb: true                 # print the traceback of a failing cell in the build log
  stderr_output: show

#######################################################################################
parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath

#######################################################################################
html:
  use_edit_page_button: false
  use_repository_button: false  # no network: no links out to a repository host
  use_issues_button: false
  use_multitoc_numbering: true  # chapters numbered continuously across parts
  home_page_in_navbar: true
  extra_footer: ""
  announcement: ""
  comments:
    hypothesis: false           # would load a script from the web
    utterances: false

# Launch buttons (Binder, JupyterHub, Colab, Deepnote, Thebe live code) all need the network: off.
launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

# PDF edition: jupyter-book build book/ --builder pdflatex  ->  book/_build/latex/reinforce-edu.pdf
# (TeX from Debian: texlive-xetex latexmk texlive-fonts-recommended texlive-latex-extra
# fonts-dejavu-core fonts-freefont-otf; book/pdf_check.py checks the result.)
latex:
  latex_engine: xelatex         # unicode (π, θ, → ↑ ← ↓) in text, code and outputs
  use_jupyterbook_latex: true   # parts as \part, the intro as front matter
  latex_documents:
    targetname: reinforce-edu.tex

# Bibliography (sphinxcontrib-bibtex, loaded by Jupyter Book 1 itself): {cite}`key`, {cite:t}`key`,
# and the list on references.md. An unknown key is a warning, hence an error under -W.
bibtex_bibfiles:
  - references.bib

#######################################################################################
sphinx:
  extra_extensions:
    - sphinx-mathjax-offline    # bundles MathJax 3 in _static (the default loads it from a CDN)
    - sphinx_exercise           # {exercise}, {solution}
    - sphinx_proof              # {prf:definition}, {prf:theorem}, {prf:proof}, {prf:ref}
  local_extensions:
    parallel_execute: _ext      # runs the notebooks MyST-NB would run, in parallel, into its cache, before reading
    notebook_download: _ext     # adds ".ipynb" (the executed notebook) to the download menu
    latex_fixes: _ext           # PDF only: {ref} to an exercise, parts' captions, unnumbered back matter, bibliography
    number_check: _ext          # every build: a number typed into the prose (not glued, not in number_ledger.yml) is a warning
    reader_pages: _ext          # every build: ({eq}`...`) printing "((4.5))" is a warning
    figures: _ext               # every build: alt text from the plotting helpers' descriptions; an image without a real alt or a caption is a warning
    html_a11y: _ext             # HTML: no script twice (THEBE_JS_URL error), code-cell toggles and bibliography for screen readers
  # Merge the `config` below into what Jupyter Book generates (e.g. keep its html_theme_options).
  recursive_update: true
  config:
    html_context:
      default_mode: light       # (html_theme_options: default_mode is rejected under -W)
    html_theme_options:
      use_download_button: true # "download .ipynb / .md" of each page
      use_fullscreen_button: true
      use_source_button: false
    html_show_copyright: true
    # Two theme components (pydata-sphinx-theme's file names) whose accessible names contain their visible
    # text: the search field and the colour-mode button.
    templates_path: [_templates]
    # MathJax 3.2.2 (sphinx-mathjax-offline). Formulas are not Tab stops (181 of chapter 13's 282 were);
    # a reader who wants them can tick "Include in Tab Order" in MathJax's menu, which the "Math settings"
    # button in the article header opens by keyboard (_static/a11y.js), as does a right click on a formula.
    # Screen readers read the hidden MathML copy (assistiveMml, kept on). The explorer is off and cannot be turned on:
    # from file:// its speech engine cannot load its rules and MathJax then typesets nothing
    # (_static/a11y.js also switches off a stored setting and disables the menu item).
    mathjax3_config:
      options:
        menuOptions:
          settings:
            inTabOrder: false
            assistiveMml: true
            explorer: false
            collapsible: false
    # Search must work when the book is opened from file:// (no web server). Sphinx's
    # result snippets fetch() each hit page, which browsers block on file:// (CORS):
    # the search page then logs errors. Results list titles only.
    html_show_search_summary: false
    # Figures, tables and equations are numbered; {numref} and {eq} work.
    numfig: true
    math_numfig: true
    math_number_all: false      # only labelled equations get a number
    math_eqref_format: "({number})"
    numfig_secnum_depth: 1      # equation (3.2) = 2nd numbered item of chapter 3
    myst_heading_anchors: 3     # [text](page.md#some-heading) links work
    # ---- PDF (LaTeX builder only; the HTML does not read these) ----
    latex_use_xindy: false      # makeindex (in TeX Live) instead of Debian's big xindy
    latex_domain_indices: false # no "Proof Index" of raw labels (def-mdp, ...) at the end; the Index of the glossary stays
    # The class of sphinx-jupyterbook-latex requires bbm.sty (texlive-fonts-extra,
    # about 1 GB); _latex/bbm.sty is a stand-in (\mathbbm = \mathbb; the book uses neither).
    latex_additional_files: [_latex/bbm.sty]
    latex_elements:
      papersize: a4paper
      # DejaVu in every style has every glyph the pages use (→ ↑ ← ↓, Greek, the
      # subscripts ₜ of the glossary, box drawing); math: unicode-math's Latin Modern Math.
      # Code is never hyphenated (HyphenChar=None). Inline code breaks at its spaces, and after an underscore or a
      # hyphen only in text (narrow table cells; preamble): not at . , ; / (sphinxsetup inlineliteralwraps=false).
      fontpkg: |
        \setmainfont{DejaVu Serif}[Scale=0.92]
        \setsansfont{DejaVu Sans}[Scale=0.92]
        \setmonofont{DejaVu Sans Mono}[Scale=0.84,HyphenChar=None]
      # A cell's math output (SymPy's aligned derivations) shrinks to the width of the
      # page if it is wider; so does an unnumbered display in the text.
      preamble: |
        \usepackage{environ,adjustbox}
        \setlength{\tymin}{48pt}
        \makeatletter\patchcmd{\l@chapter}{1.5em}{2.2em}{}{}\patchcmd{\l@section}{2.3em}{2.8em}{}{}\renewcommand{\@pnumwidth}{2.2em}\makeatother
        \RenewEnviron{equation*}{\begin{center}\renewenvironment{split}{\begin{aligned}}{\end{aligned}}\adjustbox{max width=\linewidth}{$\displaystyle\BODY$}\end{center}}
        % A line may break after an underscore (grpo_no_length, group_estimators in narrow table cells; code is
        % never hyphenated: HyphenChar=None above).
        \makeatletter\DeclareRobustCommand{\_}{\ifmmode\nfss@text{\textunderscore}\else\textunderscore\allowbreak\hspace{0pt}\fi}\makeatother
        % ... and after a hyphen inside inline code (eq-bellman-general-expectation in the table of equations).
        \protected\def\hyphenthenbreak#1{\mbox{-}\allowbreak}\renewcommand*{\sphinxhyphenininlineliteral}{\hyphenthenbreak}
        % The bibliography sits on the references page (_ext/latex_fixes.py moves it there): no chapter of its own.
        \makeatletter\renewenvironment{sphinxthebibliography}[1]{\begingroup\let\chapter\@gobbletwo\let\@mkboth\@gobbletwo\begin{thebibliography}{#1}}{\end{thebibliography}\endgroup}\makeatother
        % Code and outputs break only at spaces: not inside a word, not after _ . , ; / (a block whose longest
        % line is too long is set smaller instead: _ext/latex_fixes.py).
        % A blank page before a chapter or part that opens on the right is blank: no running head or footer.
        \makeatletter\renewcommand*{\cleardoublepage}{\clearpage\if@twoside\ifodd\c@page\else\hbox{}\thispagestyle{empty}\newpage\fi\fi}\makeatother
        % Pygments' \PYGZus is \_, which may break (above): in code an underscore is a plain character.
        \AtBeginEnvironment{sphinxVerbatim}{\renewcommand*{\sphinxbreaksatspecials}{}\renewcommand*{\sphinxbreaksafteractivelist}{}\def\PYGZus{\textunderscore}}
        % Long tables (_ext/latex_fixes.py): caption, header and a few rows together; ragged-right cells; a table
        % without a caption continues as "(continued)", not as "Table 16.1 -- continued" of a table with no number.
        \usepackage{needspace,ragged2e}
        \makeatletter
        \newcommand{\spxlongtablesetup}{\Needspace*{8\baselineskip}\let\spx@AtStartPar\sphinxAtStartPar\def\sphinxAtStartPar{\RaggedRight\spx@AtStartPar}}
        \def\spx@uncaptioned#1continued from previous page{(continued)}
        \newcommand{\spxuncaptionedtable}{\def\tablename{\spx@uncaptioned}}
        \makeatother
        % Short tables (tabulary): ragged-right columns, not justified ones with wide gaps in narrow cells.
        \newcolumntype{T}{L}
        % The index: entries in the text font, not in typewriter.
        \renewcommand{\sphinxstyleindexentry}[1]{#1}
        % Figures' alt text in the PDF (/Alt, read by screen readers): _ext/latex_fixes.py wraps each image.
        \usepackage{accsupp}
        % Document metadata and bookmarks.
        \hypersetup{pdfsubject={REINFORCE and the policy gradient, from the ground up: a textbook companion},
          pdfkeywords={reinforcement learning, REINFORCE, policy gradient, Bellman equation, GRPO, TRL},
          pdflang={en}, pdfdisplaydoctitle=true, bookmarksnumbered=true, bookmarksopen=true, bookmarksopenlevel=0}
      # Code and outputs wrap at spaces only (a long line's block is set smaller: _ext/latex_fixes.py).
      sphinxsetup: "verbatimwrapslines=true, verbatimforcewraps=false, verbatimhintsturnover=false, inlineliteralwraps=false"
      fvset: \fvset{fontsize=\small}
    # hide_solutions: the student edition shows each {solution} (as a dropdown).
    # A teacher/exam build that drops every solution from the HTML: set this to true,
    # or build from an edited copy kept beside this one (paths such as _ext are relative
    # to the config file; book/_config.teacher.yml is git-ignored):
    #   sed 's/hide_solutions: false/hide_solutions: true/' book/_config.yml > book/_config.teacher.yml
    #   jupyter-book build book/ --config book/_config.teacher.yml --path-output /tmp/teacher-book
    hide_solutions: false
    # _ext/parallel_execute.py starts these pages first, slowest first (their execution times in a cold build with
    # the kernels' threads waiting asleep, 21 Dec 2026, load 11-13: chapter 17 135 s, 11 133 s, 16 66 s, 13 48 s,
    # notation 27 s, 15 26 s, 14 25 s, 10 22 s, 12 21 s; the order only decides which runs when, never what runs)
    parallel_execute_first: [chapters/17_distributed, chapters/11_training_loop, chapters/16_trl, chapters/13_variance,
                             notation, chapters/15_language_models, chapters/14_surrogate,
                             chapters/10_objective_expectation, chapters/12_gradient_flow]
