# Table of contents (Jupyter Book 1.x, sphinx-external-toc). Chapters are numbered
# continuously across the two parts (html.use_multitoc_numbering in _config.yml).
format: jb-book
root: intro
parts:
  - caption: "Part I — The world before the gradient"
    numbered: true
    chapters:
      - file: chapters/01_rl_problem
      - file: chapters/02_mdp
      - file: chapters/03_trajectories_returns
      - file: chapters/04_values_bellman
      - file: chapters/05_general_bellman
      - file: chapters/06_v_versus_q
      - file: chapters/07_neural_stochastic
      - file: chapters/08_policy
      - file: chapters/09_objective_trajectory
      - file: chapters/10_objective_expectation
      - file: chapters/11_training_loop
  - caption: "Part II — The gradient"
    numbered: true
    chapters:
      - file: chapters/12_gradient_flow
      - file: chapters/13_variance
      - file: chapters/14_surrogate
  - caption: "Part III — Language models"
    numbered: true
    chapters:
      - file: chapters/15_language_models
      - file: chapters/16_trl
      - file: chapters/17_distributed
  - caption: "Back matter"
    chapters:
      - file: notation
      - file: references
