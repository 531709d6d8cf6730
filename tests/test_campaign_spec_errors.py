"""Spec errors of ``cosim sweep`` (issue 21): the usage exit code 2, the spec file's name, the
key, and what is allowed; never a bare Python message (``math.sqrt() takes exactly one
argument``, ``<empty message>``, a codec error without the file)."""

from __future__ import annotations

import pytest

from cosim.campaign.spec import MAX_EXPR_DEPTH, CampaignError, load_spec
from cosim.cli import main

HEAD = """
[campaign]
stop_time = 1.0
step = 1e-3

[system]
paper_loop = true

[grid]
k = [1.0, 2.0]
"""


def _sweep(tmp_path, capsys, body: bytes | str):
    spec = tmp_path / "my spec.toml"
    spec.write_bytes(body if isinstance(body, bytes) else body.encode())
    code = main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--check"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert str(spec) in err, err
    return err


def _derived(expr: str) -> str:
    return HEAD + f'\n[derived]\n"Arm.d_amp[1]" = "{expr}"\n'


def test_a_function_given_too_many_arguments(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, _derived("sqrt(k, 2)"))
    assert "derived Arm.d_amp[1]: sqrt() takes 1 argument, got 2" in err
    assert "log(x[, base])" in err and "math.sqrt" not in err


def test_a_function_given_no_argument(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, _derived("min()"))
    assert "min() takes 2 or more arguments, got 0" in err and "expected at least" not in err


@pytest.mark.parametrize("n", [MAX_EXPR_DEPTH + 5, 990])
def test_a_deeply_nested_unary_expression(tmp_path, capsys, n):
    err = _sweep(tmp_path, capsys, _derived("-" * n + "k"))
    assert f"nested too deeply (at most {MAX_EXPR_DEPTH} levels)" in err


def test_a_too_long_expression(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, _derived("+".join(["k"] * 600)))
    assert "expression of 1199 characters (at most 1000)" in err


def test_an_unknown_function_lists_the_allowed_ones(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, _derived("hypot(k, k)"))
    assert "unknown function" in err and "sqrt(x)" in err


def test_a_spec_that_is_not_utf8(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, b"\xff\xfe[campaign]\n")
    assert "not UTF-8 text (byte 0xff at offset 0)" in err and "codec" not in err


def test_invalid_toml_names_file_and_line(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, HEAD + "\n[metrics\n")
    assert "invalid TOML" in err and "line 12" in err


def test_a_semantic_error_names_the_file_and_key(tmp_path, capsys):
    err = _sweep(tmp_path, capsys, HEAD.replace("step = 1e-3", "step = -1"))
    assert "campaign.step" in err or "step" in err
    with pytest.raises(CampaignError, match="my spec.toml"):
        load_spec(tmp_path / "my spec.toml")
