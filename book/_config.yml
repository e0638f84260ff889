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

latex:
  latex_engine: xelatex         # unicode (π, θ) in titles

#######################################################################################
sphinx:
  extra_extensions:
    - sphinx-mathjax-offline    # bundles MathJax 3 in _static (the default loads it from a CDN)
    - sphinx_exercise           # {exercise}, {solution}
    - sphinx_proof              # {prf:definition}, {prf:theorem}, {prf:proof}, {prf:ref}
  local_extensions:
    notebook_download: _ext     # adds ".ipynb" (the executed notebook) to the download menu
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
    # hide_solutions: the student edition shows each {solution} (as a dropdown).
    # A teacher/exam build that drops every solution from the HTML: set this to true,
    # or build from an edited copy kept beside this one (paths such as _ext are relative
    # to the config file; book/_config.teacher.yml is git-ignored):
    #   sed 's/hide_solutions: false/hide_solutions: true/' book/_config.yml > book/_config.teacher.yml
    #   jupyter-book build book/ --config book/_config.teacher.yml --path-output /tmp/teacher-book
    hide_solutions: false
