"""``rangedock check``: verdict, margins, suggestions and exit codes."""

from __future__ import annotations

import re

import pytest

from rangedock.cli import main

PAPER = ["--period", "0.1", "--max-speed", "0.75"]


def _check(*gains: str) -> list[str]:
    alpha, beta, C = gains
    return ["check", *PAPER, "--estimator-gain", alpha, "--control-gain", beta, "--excitation-gain", C]


def test_paper_gains_hold(capsys):
    assert main(_check("10", "5", "4")) == 0
    out = capsys.readouterr().out
    assert "condition (9)" in out and "0.05625" in out and "margin 1.94375" in out
    assert "condition (10)" in out and "margin 1" in out
    assert "(9) and (10) hold" in out


def test_broken_9_exit_1_names_the_limit(capsys):
    assert main(_check("400", "5", "4")) == 1
    out = capsys.readouterr().out
    assert "condition (9)" in out and "FAILS" in out and "estimator_gain must be at most 355.555" in out


@pytest.mark.parametrize(
    "gains, rule",
    [
        (("10", "1", "1"), "excitation_gain C = 1 is not below control_gain beta = 1"),  # Fig. 2a/2b
        (("10", "12", "4"), "control_gain must be < 10"),
        (("400", "12", "20"), "estimator_gain must be at most 355.555"),
    ],
)
def test_broken_10_exit_1_and_the_suggestion_satisfies_both(gains, rule, capsys):
    assert main(_check(*gains)) == 1
    out = capsys.readouterr().out
    assert rule in out
    match = re.search(r"--estimator-gain (\S+) --control-gain (\S+) --excitation-gain (\S+)", out)
    assert match, out
    assert main(_check(*match.groups())) == 0


def test_dimension_3_and_invalid_value(capsys):
    assert main([*_check("10", "5", "4"), "--dimension", "3"]) == 0
    assert "m = 3" in capsys.readouterr().out
    assert main(_check("-1", "5", "4")) == 2
    assert "estimator_gain must be > 0" in capsys.readouterr().err


def test_missing_option_is_a_usage_error():
    with pytest.raises(SystemExit) as exc:
        main(["check", "--period", "0.1"])
    assert exc.value.code == 2


def test_the_bound_of_9_never_invites_a_gain_that_fails(capsys):
    # 2 / (0.1 * 0.75)^2 = 355.555...: "< 355.56" rounded up, and 355.56 itself fails (9)
    assert main(_check("355.56", "5", "4")) == 1
    out = capsys.readouterr().out
    assert "FAILS" in out and "355.56" not in out.split("FAILS")[1].replace("355.56 *", "")
    bound = float(re.search(r"estimator gain must be at most ([0-9.]+)", out).group(1))
    assert bound == 355.555
    assert main(_check(str(bound), "5", "4")) == 0  # the bound it states holds
    capsys.readouterr()
    # a limit 6 digits show exactly is stated as the strict bound it is: T = 0.25, U = 1 gives 32
    assert main(["check", "--period", "0.25", "--max-speed", "1", "--estimator-gain", "32",
                 "--control-gain", "3", "--excitation-gain", "2"]) == 1
    assert "estimator gain must be < 32)" in capsys.readouterr().out
