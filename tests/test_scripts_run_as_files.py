"""Every study script runs as the README writes it, ``.venv/bin/python scripts/NAME.py``, from
the checkout's root without PYTHONPATH: ``--help`` prints its usage and exits 0. (Run as a
file, Python puts scripts/ on the path, not the root: a script importing ``scripts.…`` or
``tests.…`` failed with ModuleNotFoundError until it put the root there itself.)"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "scripts").glob("*.py")
                 if "argparse" in p.read_text() and p.name != "__init__.py")


def test_the_study_scripts_are_found():
    assert {"tracking_study.py", "mission_oracle_study.py", "loiter_study.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_a_script_runs_as_a_file_from_the_root(name):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    p = subprocess.run([sys.executable, f"scripts/{name}", "--help"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "usage:" in p.stdout


def test_the_failsafe_study_imports_its_helpers_as_a_file():
    """scripts/failsafe_study.py has no options (it runs the study): its imports, run as a
    file from the root, are checked by compiling and importing it without running main."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    # the path Python gives a file it runs: its own folder first, not the working directory
    code = ("import os, runpy, sys; sys.path = [os.path.abspath('scripts')] + "
            "[p for p in sys.path[1:] if p not in ('', os.getcwd())]; "
            "runpy.run_path('scripts/failsafe_study.py', run_name='not_main')")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
