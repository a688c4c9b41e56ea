"""Packaging: declared dependencies match what the code imports, the lock pins them all within
their ranges, and the default configs come from package data.

The wheel itself (built, installed outside the checkout, run) is exercised by ``.ci/run``.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from functools import cache
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from explorer_config import default_path

ROOT = Path(__file__).resolve().parent.parent
OURS = {"autopilot", "sitl", "drivers", "mission", "explorer_config", "scripts", "tests"}
#: Where each extra may be used: the boat's code only the core.
CORE_DIRS = ("autopilot", "drivers", "mission", "config")
SIM_DIRS = ("sitl",)
#: Modules that sitl/extras.py imports by name (strings, so ast does not see them), by extra.
SIM_GUARDED = {"matplotlib", "tqdm"}
STUDY_GUARDED = {"casadi", "dask"}  # dask.distributed is the 'distributed' distribution
GUARDED = SIM_GUARDED | STUDY_GUARDED
#: Declared for a library of ours to use, not imported by our code: distribution → who needs it.
USED_INDIRECTLY = {"msgpack": "python-can's udp_multicast interface (drivers/can_bus.py)"}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _declared(group: str) -> dict[str, Requirement]:
    proj = _pyproject()["project"]
    reqs = proj["dependencies"] if group == "core" else proj["optional-dependencies"][group]
    out = {}
    for text in reqs:
        r = Requirement(text)
        if _norm(r.name) != "explorer-usv":  # dev pulls in the sim extra
            out[_norm(r.name)] = r
    return out


def _third_party_imports(dirs: tuple[str, ...]) -> dict[str, set[str]]:
    """Top-level third-party module → files importing it (module level or inside functions)."""
    found: dict[str, set[str]] = {}
    for d in dirs:
        for f in (ROOT / d).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    top = n.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in OURS | {"__future__"}:
                        found.setdefault(top, set()).add(str(f.relative_to(ROOT)))
    return found


@cache
def _module_dists() -> dict[str, list[str]]:
    return packages_distributions()  # reads every installed RECORD: once


def _dist_of(module: str) -> str:
    dists = _module_dists().get(module)
    assert dists, f"module {module!r} is imported but no installed distribution provides it"
    return _norm(dists[0])


def test_boat_code_imports_only_core_dependencies() -> None:
    core = _declared("core")
    for mod, files in _third_party_imports(CORE_DIRS).items():
        dist = _dist_of(mod)
        assert dist in core, (
            f"{sorted(files)} import {mod!r} (distribution {dist!r}), which is not a core "
            "dependency in pyproject.toml: add it with a bounded range, then "
            "`bash scripts/lock.sh`")


def test_simulator_imports_are_declared_and_sim_extras_are_guarded() -> None:
    allowed = _declared("core") | _declared("sim") | _declared("study")
    for mod, files in _third_party_imports(SIM_DIRS).items():
        dist = _dist_of(mod)
        assert dist in allowed, (
            f"{sorted(files)} import {mod!r} ({dist!r}), declared neither in the core "
            "dependencies nor in the 'sim' or 'study' extra")
        assert mod not in GUARDED or files == {"sitl/extras.py"}, (
            f"{sorted(files)} import {mod!r} directly: use sitl.extras so that an install "
            "without the extra gets an error naming the extra")


def test_study_extra_is_what_sitl_extras_guards() -> None:
    """The 'study' extra brings exactly what the oracle and the sweeps import through
    sitl.extras (casadi; dask and its distributed scheduler)."""
    assert set(_declared("study")) == {_dist_of(m) for m in STUDY_GUARDED} | {"distributed"}
    sources = {f: (ROOT / f).read_text() for f in ("sitl/oracle.py", "sitl/sweep.py")}
    assert 'require("casadi"' in sources["sitl/oracle.py"]
    assert 'require("dask.distributed"' in sources["sitl/sweep.py"]


def test_every_declared_runtime_dependency_is_used() -> None:
    """A dependency nothing imports comes in with the code that uses it, not before."""
    used = {_dist_of(m) for m in _third_party_imports(CORE_DIRS + SIM_DIRS)}
    used |= {_dist_of(m) for m in GUARDED} | {"distributed"} | set(USED_INDIRECTLY)
    for name in [*_declared("core"), *_declared("sim"), *_declared("study")]:
        assert name in used, f"{name} is declared in pyproject.toml but nothing imports it"


def test_tests_and_scripts_imports_are_declared() -> None:
    allowed = _declared("core") | _declared("sim") | _declared("dev") | _declared("study")
    # pytest itself brings packaging; hypothesis brings sortedcontainers.
    indirect = {"packaging"}
    for mod, files in _third_party_imports(("tests", "scripts")).items():
        if mod in indirect:
            continue
        dist = _dist_of(mod)
        assert dist in allowed, f"{sorted(files)} import {mod!r} ({dist!r}), not declared"


def _lock() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            r = Requirement(line)
            (spec,) = r.specifier
            assert spec.operator == "==", f"requirements.lock: {line!r} is not an exact pin"
            pins[_norm(r.name)] = spec.version
    return pins


def test_lock_pins_every_declared_dependency_within_its_range() -> None:
    pins = _lock()
    for group in ("core", "sim", "dev", "study"):
        for name, req in _declared(group).items():
            assert name in pins, (
                f"{name} ({group}) is in pyproject.toml but not in requirements.lock: "
                "run `bash scripts/lock.sh` and commit the lock")
            assert req.specifier.contains(pins[name], prereleases=True), (
                f"requirements.lock pins {name}=={pins[name]} outside pyproject's "
                f"{req.specifier}: run `bash scripts/lock.sh`")


def test_every_declared_dependency_has_a_bounded_range() -> None:
    for group in ("core", "sim", "dev", "study"):
        for name, req in _declared(group).items():
            ops = {s.operator for s in req.specifier}
            assert "==" in ops or ({">=", "<"} <= ops), (
                f"{name} ({group}): {req.specifier or 'no version'}; give a range "
                "'>=known,<next-major' (exact only for tools whose new releases break CI)")


def test_default_configs_are_package_data_not_checkout_paths() -> None:
    import autopilot.config
    import autopilot.control.baselines
    import autopilot.control.params
    import autopilot.guidance.config
    import drivers.can_config
    import drivers.can_dbc
    import sitl.can_config
    import sitl.inprocess
    import sitl.launch

    for path in (autopilot.config.DEFAULT_CONFIG_PATH,
                 autopilot.control.params.DEFAULT_CONTROLLER_CONFIG,
                 autopilot.control.baselines.DEFAULT_BASELINES_PATH,
                 autopilot.guidance.config.DEFAULT_GUIDANCE_CONFIG,
                 drivers.can_config.DEFAULT_CAN_CONFIG_PATH,
                 drivers.can_dbc.DEFAULT_DBC_PATH,
                 sitl.can_config.DEFAULT_SITL_CAN_CONFIG_PATH,
                 sitl.inprocess.CAN_SITL_CONFIG_PATH,
                 sitl.launch.CAN_SITL_CONFIG):
        assert path.is_file()
        assert path == default_path(path.name)
    shipped = _pyproject_setup_globs()
    for f in (ROOT / "config").rglob("*"):
        rel = f.relative_to(ROOT / "config").as_posix()
        if f.is_dir() or f.suffix in {".py", ".pyc"} or "__pycache__" in rel:
            continue
        assert any(Path(rel).match(g) for g in shipped), (
            f"config/{rel} would not be in the wheel: add it to package_data in setup.py")


def _pyproject_setup_globs() -> list[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "package_data":
            return ast.literal_eval(node.value)["explorer_config"]
    raise AssertionError("setup.py has no package_data for explorer_config")


def test_unknown_default_config_names_the_shipped_ones() -> None:
    with pytest.raises(FileNotFoundError, match=r"'nope\.yaml'.*explorer\.yaml"):
        default_path("nope.yaml")


@pytest.mark.parametrize(("argv", "blocked"), [
    (["oracle", "test1", "--seed", "1"], "casadi"),
    (["open-loop", "SCHEDULE", "--quiet"], "tqdm"),
])
def test_a_missing_extra_is_exit_3_naming_it(argv, blocked, monkeypatch, capsys, tmp_path):
    """What an install without the extra sees (the module made unimportable here)."""
    from sitl.cli import main

    monkeypatch.setitem(sys.modules, blocked, None)  # import → ImportError
    argv = [str(default_path("schedules/example.yaml")) if a == "SCHEDULE" else a for a in argv]
    if argv[0] == "open-loop":
        argv += ["--csv", str(tmp_path / "s.csv"), "--plot", str(tmp_path / "s.png")]
    assert main(argv) == 3
    extra, install = ("study", "sim,study") if blocked == "casadi" else ("sim", "sim")
    err = capsys.readouterr().err
    assert f"of the '{extra}' extra" in err and f"explorer-usv[{install}]" in err


def test_setup_rejects_an_unknown_installer_before_it_touches_anything(tmp_path) -> None:
    """scripts/setup.sh's SETUP_INSTALLER is uv (default) or pip; anything else exits 1 naming
    both, before a venv is made (run on a copy, so nothing in the checkout is touched)."""
    import os
    import subprocess

    root = Path(__file__).resolve().parent.parent
    (tmp_path / "scripts").mkdir()
    (tmp_path / "scripts" / "setup.sh").write_text((root / "scripts" / "setup.sh").read_text())
    (tmp_path / "requirements.lock").write_text((root / "requirements.lock").read_text())
    p = subprocess.run(["bash", str(tmp_path / "scripts" / "setup.sh")], capture_output=True,
                       text=True, timeout=60, env={**os.environ, "SETUP_INSTALLER": "conda"})
    assert p.returncode == 1, p
    assert "SETUP_INSTALLER=conda: must be uv or pip" in p.stderr
    assert not (tmp_path / ".venv").exists()
