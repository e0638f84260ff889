"""Tests of the reinforce-edu command line (reinforce_edu.cli and python -m reinforce_edu)."""

import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from reinforce_edu.cli import build_parser, main

# train needs the torch extra and grade the grading extra; the file imports neither (the command line imports each
# subcommand when it is parsed), so the marks are given here.
pytestmark = [pytest.mark.torch, pytest.mark.grading]


def test_train_prints_the_policy_and_its_exact_score(tmp_path, capsys):
    curve, actions = tmp_path / "curve.png", tmp_path / "actions.png"
    code = main(["train", "--world", "figure1", "--updates", "200", "--seed", "0", "--no-progress",
                 "--plot", str(curve), "--plot-actions", str(actions)])
    out = capsys.readouterr().out
    assert code == 0
    assert "batched REINFORCE: 200 updates x 32 episodes" in out
    grid = [line.split() for line in out.splitlines() if line.split()[-1:] in (["+5"],)]
    assert grid and grid[0][:3] == ["→", "→", "→"]  # the row of +5: walk right into it
    assert "optimum J* = 2.0000" in out and "exact expected return J = 1.9" in out
    assert "greedy path: (0,0) →" in out and out.count("→ (") == 4 and "(3,1)" in out
    for path in (curve, actions):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_notes_trainer_from_the_command_line(capsys):
    assert main(["train", "--trainer", "notes", "--episodes", "100", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "notes' loop: 100 episodes, one per update, Adam lr 0.001, gamma 0.99" in out
    assert "optimum J* = 2.0000" in out


def test_options_reach_the_trainer(capsys):
    code = main(["train", "--world", "figure1-slippery", "--updates", "3", "--episodes-per-update", "8", "--lr", "0.01",
                 "--baseline", "rloo", "--group-size", "4", "--full-return", "--gamma-t", "--normalize",
                 "--entropy", "0.1", "--max-grad-norm", "2", "--model", "tabular", "--gamma", "0.9",
                 "--max-steps", "50", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0
    assert ("3 updates x 8 episodes, Adam lr 0.01, gamma 0.9, model tabular, full return, baseline rloo, gamma^t, "
            "normalized, entropy 0.1, clip 2, max_steps 50, seed 0") in out


def test_recommended_settings_fill_in_what_is_not_given(capsys):
    assert main(["train", "--world", "maze", "--updates", "2", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "2 updates x 32 episodes, Adam lr 0.1, gamma 0.99, model tabular" in out and "baseline learned" in out
    assert "#" in out  # the maze's walls are drawn


def test_gymnasium_world_from_the_command_line(capsys):
    assert main(["train", "--world", "FrozenLake-v1", "--updates", "2", "--backend", "vector", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert " H " in out and out.rstrip().count("G") >= 1 and "optimum J* = 0.8235" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--world", "figure2"],
         "invalid choice: 'figure2' (choose from 'figure1', 'figure1-slippery', 'maze'"),
        (["train", "--updates", "0"], "argument --updates: must be a positive integer, got 0"),
        (["train", "--episodes-per-update", "-4"],
         "argument --episodes-per-update: must be a positive integer, got -4"),
        (["train", "--lr", "inf"], "argument --lr: must be a finite positive number, got inf"),
        (["train", "--lr", "nan"], "argument --lr: must be a finite positive number, got nan"),
        (["train", "--baseline", "median"], "invalid choice: 'median'"),
        (["train", "--gamma", "2"], "argument --gamma: must lie in [0, 1], got 2"),
    ],
)
def test_bad_arguments_exit_with_a_clear_message(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_errors_from_the_trainer_are_reported_without_a_traceback(capsys):
    code = main(["train", "--updates", "3", "--episodes-per-update", "6", "--baseline", "rloo", "--group-size", "4",
                 "--no-progress"])
    assert code == 2
    message = "reinforce-edu train: error: episodes_per_update (6) must be a multiple of group_size (4)"
    assert message in capsys.readouterr().err


def test_grade_subcommand_is_registered_when_the_grader_is_present():
    from reinforce_edu.grading import cli as grading_cli  # the grader is an optional part: only this test needs it

    args = build_parser().parse_args(["grade", "--list"])
    assert args.func is grading_cli.run


def test_python_dash_m_runs_the_same_command(monkeypatch, capsys):
    """``python -m reinforce_edu`` runs reinforce_edu/__main__.py, which calls the same main()."""
    monkeypatch.setattr(sys, "argv", ["reinforce_edu", "train", "--help"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_module("reinforce_edu", run_name="__main__")
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "--episodes-per-update" in out and "--trainer {batched,notes}" in out


_LOADED_AFTER = r"""
import contextlib, io, sys
from reinforce_edu.cli import main

def heavy():
    return sorted({name.split(".")[0] for name in sys.modules} & {"torch", "gymnasium"})

with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    main(["grade", "--help"])
print("after grade --help:", heavy())
with contextlib.redirect_stdout(io.StringIO()) as out:
    code = main(["grade", sys.argv[1]])
assert code == 0 and "all checks pass" in out.getvalue(), out.getvalue()
print("after grading:", heavy())
"""


def test_grade_imports_neither_torch_nor_gymnasium():
    """``reinforce-edu grade --help``, then grading a correct torch-free solution in the same interpreter, leave
    torch and gymnasium out of ``sys.modules`` (a fresh interpreter, so that nothing else has imported them)."""
    solution = Path(__file__).resolve().parent / "solutions" / "ex02_returns.py"
    run = subprocess.run([sys.executable, "-c", _LOADED_AFTER, str(solution)], capture_output=True, text=True,
                         timeout=240)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["after grade --help: []", "after grading: []"], run.stdout


def test_the_command_line_imports_no_subcommand_until_one_is_parsed():
    run = subprocess.run([sys.executable, "-c", "import sys, reinforce_edu.cli as cli; cli.build_parser(); "
                          "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'hypothesis'}))"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"
