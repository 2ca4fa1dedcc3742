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


def test_a_closed_stdout_ends_quietly_with_the_sigpipe_code():
    """`forcestate ... | head`: the reader leaves early; no 'error: Broken pipe', exit 141."""
    child = (
        "import sys, argparse, cases.cli as c\n"
        "def build():\n"
        "    p = argparse.ArgumentParser(); p.add_argument('--debug', action='store_true')\n"
        "    def spam(args):\n"
        "        for i in range(200000):\n"
        "            print('line', i)\n"
        "    p.set_defaults(func=spam, verb='spam'); return p\n"
        "c.build_parser = build\n"
        "sys.exit(c.main([]))\n")
    p = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.readline()
    p.stdout.close()
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=60) == 141
    assert err == ""
