# The number ledger: the outside constants the prose may quote without a cell producing them.
# Rule and format: book/CONTRIBUTING.md ("No number typed in by hand"); checked on every build by
# book/_ext/number_check.py, and by tests/test_book_numbers.py.
#
#   chapters:
#     <docname>:                 # as in _toc.yml
#       - value: "0.9"           # the number as written in the prose, quoted
#         source: "..."          # where it comes from (required, non-empty)
#
# One entry covers every occurrence of its value on that page. A value the page computes, or a
# parameter a cell sets, is glued ({glue:text}`name`), not listed here. "The notes" are the lecture
# notes the book follows (README.md); "notes §N" is their section N.

# Pages the check skips (none: every page of the book is checked).
skip: []

chapters:
  chapters/15_language_models:
    - value: "10"
      source: "outside constants: a real model's vocabulary of about 10^5 tokens (order of magnitude), and GRPO's epsilon 10^-4 added to the std (common GRPO code; group_estimators' default eps)"
  chapters/02_mdp:
    - value: "10"
      source: "the notes' step cost r = -10 (notes §4, 'set r = -10 and the agent refuses to move'), used by chapter 4"
  chapters/04_values_bellman:
    - value: "0.99"
      source: "the notes: 'gamma = 0.99 creates a roughly-100-step planning horizon' (notes §4)"
    - value: "10"
      source: "the notes: a reward 'received in 10 steps' (gamma^10 * 5), and their step cost r = -10 (notes §4); the terminal rewards scaled by 10 in the computed comparison"
    - value: "100"
      source: "the notes: 'A reward you might get in 100 steps is less trustworthy' (notes §4)"
    - value: "0.01"
      source: "the notes' step cost r = -0.01 against rewards of +-5 (notes §4)"
  chapters/05_general_bellman:
    - value: "80"
      source: "the notes' '80/20 slip' example (notes §5)"
    - value: "20"
      source: "the notes' '80/20 slip' example (notes §5)"
    - value: "0.8"
      source: "the notes' 80/20 slip: 0.8 [-1 + gamma V(s'_1)] + 0.2 [-1 + gamma V(s'_2)] (notes §5)"
    - value: "0.2"
      source: "the notes' 80/20 slip formula (notes §5)"
    - value: "3.5"
      source: "the notes' die example: E[X] = 3.5 for a fair six-sided die (notes §5)"
  chapters/07_neural_stochastic:
    - value: "2.08"
      source: "Tromp (2016), the number of legal 19x19 Go positions, 2.08 x 10^170 ({cite}`tromp2016`; the hidden cell holds the count as a constant with this citation)"
    - value: "10"
      source: "Tromp (2016): 2.08 x 10^170 legal Go positions"
    - value: "170"
      source: "Tromp (2016): 2.08 x 10^170 legal Go positions"
  chapters/08_policy:
    - value: "0.4"
      source: "the notes' policy at (2, 3): pi(. | (2, 3)) = (0.4, 0.3, 0.2, 0.1) (notes §9)"
    - value: "0.3"
      source: "the notes' policy at (2, 3) (notes §9)"
    - value: "0.2"
      source: "the notes' policy at (2, 3) (notes §9)"
    - value: "0.1"
      source: "the notes' policy at (2, 3) (notes §9)"
  chapters/09_objective_trajectory:
    - value: "10.0"
      source: "the notes' worked objective: ... = -10.0 (notes §10); the exact value is glued next to it"
    - value: "0.4"
      source: "the notes' probabilities of the worked trajectory's actions: 0.4, 0.3, 0.5, 0.7"
    - value: "0.3"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.5"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.7"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.92"
      source: "the notes' rounded logarithm log(0.4) = -0.92 (quoted as the notes' arithmetic; a hidden cell asserts it)"
    - value: "1.20"
      source: "the notes' rounded logarithm log(0.3) = -1.20"
    - value: "0.69"
      source: "the notes' rounded logarithm log(0.5) = -0.69"
    - value: "0.36"
      source: "the notes' rounded logarithm log(0.7) = -0.36"
    - value: "1.84"
      source: "the notes' rounded term 2(-0.92) = -1.84 (a hidden cell asserts the notes' sum)"
    - value: "3.60"
      source: "the notes' rounded term 3(-1.20) = -3.60"
    - value: "2.76"
      source: "the notes' rounded term 4(-0.69) = -2.76"
    - value: "1.80"
      source: "the notes' rounded term 5(-0.36) = -1.80"
  chapters/10_objective_expectation:
    - value: "0.4"
      source: "the notes' probabilities of the worked trajectory's actions: 0.4, 0.3, 0.5, 0.7"
    - value: "0.3"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.5"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.7"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.8"
      source: "the notes' 80% chance that a move goes where intended (notes §5), the slippery world's P factor"
    - value: "20"
      source: "the notes: 'episodes of length up to 20 steps ... roughly 4^20' trajectories (notes §11)"
  chapters/11_training_loop:
    - value: "0.99"
      source: "the notes' training loop: gamma = 0.99 (notes §12)"
    - value: "10"
      source: "the notes' training loop: learning_rate = 1e-3, written 10^-3 (notes §12)"
    - value: "10,000"
      source: "the notes' training loop: num_episodes = 10000 (notes §12)"
  chapters/12_gradient_flow:
    - value: "0.4"
      source: "the notes' policy at (2, 3): pi(. | (2, 3)) = (0.4, 0.3, 0.2, 0.1) (notes §9)"
    - value: "0.3"
      source: "the notes' policy at (2, 3)"
    - value: "0.2"
      source: "the notes' policy at (2, 3)"
    - value: "0.1"
      source: "the notes' policy at (2, 3)"
    - value: "0.99"
      source: "the notes' training loop: gamma = 0.99 (notes §12)"
  chapters/14_surrogate:
    - value: "0.4"
      source: "the notes' probabilities of the worked trajectory's actions: 0.4, 0.3, 0.5, 0.7"
    - value: "0.3"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.5"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "0.7"
      source: "the notes' probabilities of the worked trajectory's actions"
    - value: "10.0"
      source: "the notes' worked objective -10.0 (notes §10)"
    - value: "0.99"
      source: "the notes' training loop: gamma = 0.99; the cosine bound 0.99 of the table is asserted by a hidden cell"
  notation:
    - value: "0.99"
      source: "the notes: 'gamma = 0.99 creates a roughly-100-step planning horizon' (notes §4)"
    - value: "100"
      source: "the notes: 'a roughly-100-step planning horizon' (notes §4)"
