"""The ``q1course`` command and its doctor."""

import json
import subprocess
import sys
from pathlib import Path

from q1course import doctor
from q1course.__main__ import COMMANDS, main

ROOT = Path(__file__).resolve().parent.parent


def test_unknown_command_is_refused_with_the_list(capsys):
    assert main(["fly"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'fly'" in err
    assert all(name in err for name in COMMANDS)


def test_no_command_prints_usage_and_fails(capsys):
    assert main([]) == 2
    assert "usage: q1course COMMAND" in capsys.readouterr().err


def test_every_command_has_help():
    for name in COMMANDS:
        run = subprocess.run(
            [sys.executable, "-m", "q1course", name, "--help"], capture_output=True, text=True
        )
        assert run.returncode == 0, (name, run.stderr)
        assert "usage:" in run.stdout


def test_doctor_passes_here_and_exits_cleanly():
    run = subprocess.run(
        [sys.executable, "-m", "q1course", "doctor"], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "FAIL" not in run.stdout and "All checks passed." in run.stdout
    assert run.stderr == ""  # renderers closed: no EGL traceback at exit


def test_doctor_reports_a_failed_check(monkeypatch, capsys):
    monkeypatch.setattr(doctor, "PACKAGES", ("numpy", "no-such-package-q1"))
    assert doctor.main([]) == 1
    out = capsys.readouterr().out
    assert "FAIL  packages installed" in out and "no-such-package-q1 MISSING" in out


def test_lab_settings_turn_off_the_news_pop_up():
    # make lab copies them into the venv; each value must be one the installed JupyterLab accepts.
    overrides = json.loads((ROOT / "assets" / "jupyterlab" / "overrides.json").read_text())
    schemas = Path(sys.prefix) / "share" / "jupyter" / "lab" / "schemas"
    for plugin, values in overrides.items():
        package, name = plugin.rsplit(":", 1)
        properties = json.loads((schemas / package / f"{name}.json").read_text())["properties"]
        for key, value in values.items():
            allowed = [c["const"] for c in properties[key].get("oneOf", [])] or [True, False]
            assert value in allowed, (plugin, key, value, allowed)
    assert overrides["@jupyterlab/apputils-extension:notification"]["fetchNews"] == "false"
