"""The command line dispatcher: verbs found, errors as one stderr line."""

import subprocess
import sys

import pytest

from cases.cli import main


def test_help_lists_the_case_verb(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    assert "case" in capsys.readouterr().out


def test_unknown_study_is_one_line_on_stderr(capsys):
    assert main(["case", "no-such-study"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown study 'no-such-study'" in err


def test_console_script_runs_as_module():
    out = subprocess.run([sys.executable, "-m", "cases.cli", "case", "list"],
                         capture_output=True, text=True, check=True)
    assert out.stderr == ""
