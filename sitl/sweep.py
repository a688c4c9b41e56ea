"""Sweeps on Dask: a grid of closed-loop runs, one row per run in one CSV table, resumable.

    usv-sim sweep SPEC.yaml --out FILE [--scheduler ADDRESS] [--workers N]

The grid is scenario × controller × seed × disturbance scale × parameter values
(:class:`SweepSpec`, validated: unknown keys are errors naming the key). Every run is one Dask
task (:func:`run_one`, a pure function of its row and the config file) on a
``distributed.LocalCluster`` bound to 127.0.0.1 with the dashboard off, or on an existing
scheduler (``--scheduler tcp://127.0.0.1:8786``, started as ``dask scheduler --host 127.0.0.1``
plus ``dask worker``). Rows are appended to the table as they finish (a tqdm bar counts them);
on a restart the rows whose ``status`` is ``ok`` are kept and skipped, any other row of the
same run is dropped and the run is tried again. A run that raises, or whose worker dies, is
recorded with ``status = error`` and its error text; it never stops the sweep. Every row carries
the code version (``git describe --always --dirty``) and the config file.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import logging
import math
import os
import subprocess
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from autopilot.config import ConfigError, load_yaml_mapping
from sitl.scenarios import CONTROLLERS, SCENARIOS

#: parameters a spec may vary besides controller-config overrides (``controller.<dotted key>``)
RUN_PARAMS = ("rho_zeta", "reference_speed_m_s")

#: the table's columns, in order: the run's coordinates, then its metrics, then bookkeeping
KEY_COLUMNS = ("run_id", "scenario", "controller", "seed", "scale_current", "scale_wind",
               "scale_waves", "duration_s", "params")
METRIC_COLUMNS = (
    "cumulative_cost", "error_cost", "input_change_cost", "rms_cross_track_m",
    "max_abs_cross_track_m", "rms_along_track_m", "rms_heading_error_rad",
    "final_position_error_m", "lost_track", "held", "actuator_violations_magnitude",
    "actuator_violations_rate", "qp_solves", "qp_not_solved", "qp_max_slack", "qp_mean_slack",
    "step_time_ms_median", "step_time_ms_p99", "step_time_ms_max", "sim_time_s",
    "wall_time_s", "realtime_factor",
)
BOOK_COLUMNS = ("status", "error", "code_version", "config", "worker", "finished_utc")
COLUMNS = KEY_COLUMNS + METRIC_COLUMNS + BOOK_COLUMNS


class SpecError(ValueError):
    """A sweep spec is unreadable or invalid; the message names the file and the key."""


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class ScaleSpec(_S):
    """One disturbance level: scales of the default current, wind and waves
    (sitl/disturbance.py)."""

    current: float = Field(default=1.0, ge=0.0, le=10.0, allow_inf_nan=False)
    wind: float = Field(default=1.0, ge=0.0, le=10.0, allow_inf_nan=False)
    waves: float = Field(default=1.0, ge=0.0, le=10.0, allow_inf_nan=False)


class SweepSpec(_S):
    """The grid. ``params`` maps a parameter name to the list of its values (Cartesian
    product): ``rho_zeta``, ``reference_speed_m_s`` (Tests 2/3), or ``controller.SET.SECTION.KEY``
    (a key of config/controller.yaml, e.g. ``controller.ours.mpc.horizon_np``)."""

    name: str = Field(min_length=1, max_length=80)
    scenarios: list[str] = Field(min_length=1)
    controllers: list[str] = Field(min_length=1)
    seeds: list[int] = Field(min_length=1)
    scales: list[ScaleSpec] = Field(default_factory=lambda: [ScaleSpec()], min_length=1)
    duration_s: float | None = Field(default=None, gt=0.0, le=3600.0, allow_inf_nan=False)
    params: dict[str, list[Any]] = Field(default_factory=dict)

    @field_validator("scenarios")
    @classmethod
    def _scen(cls, v: list[str]) -> list[str]:
        bad = [s for s in v if s not in SCENARIOS]
        if bad:
            raise ValueError(f"unknown scenario(s) {bad}; allowed: {sorted(SCENARIOS)}")
        return v

    @field_validator("controllers")
    @classmethod
    def _ctrl(cls, v: list[str]) -> list[str]:
        bad = [c for c in v if c not in CONTROLLERS]
        if bad:
            raise ValueError(f"unknown controller(s) {bad}; allowed: {list(CONTROLLERS)}")
        return v

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: list[int]) -> list[int]:
        bad = [s for s in v if not 0 <= s < 2**32]
        if bad:
            raise ValueError(f"seeds {bad} out of range; allowed: integers in [0, 2^32)")
        return v

    @field_validator("params")
    @classmethod
    def _params(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for k, vals in v.items():
            if k not in RUN_PARAMS and not k.startswith("controller."):
                raise ValueError(f"unknown parameter {k!r}; allowed: {list(RUN_PARAMS)} or "
                                 "'controller.<set>.<section>.<key>' of config/controller.yaml")
            if not vals:
                raise ValueError(f"parameter {k!r} has an empty list of values")
            if k.startswith("controller."):
                _controller_override({k: vals[0]})  # raises naming the key
        return v


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec; :class:`SpecError` names file, key and rule."""
    p = Path(path)
    try:
        # The project's one YAML reader: a duplicated key is an error, not a silent overwrite.
        data = load_yaml_mapping(p)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        msgs = []
        for e in exc.errors():
            key = ".".join(str(x) for x in e["loc"]) or "(top level)"
            if e["type"] == "extra_forbidden":
                msgs.append(f"{key}: unknown key (allowed here: "
                            f"{_allowed_keys(e['loc'])})")
            else:
                msgs.append(f"{key}: {e['msg']}")
        raise SpecError(f"{p}: " + "; ".join(msgs)) from None


def _allowed_keys(loc: tuple) -> str:
    model: type[BaseModel] = ScaleSpec if "scales" in loc else SweepSpec
    return ", ".join(model.model_fields)


def _controller_override(params: dict[str, Any]):
    """ControllerConfig with ``controller.SET.SECTION.KEY`` overrides applied and re-validated."""
    from autopilot.control.params import ControllerConfig, load_controller_config

    base = load_controller_config().model_dump()
    for key, val in params.items():
        parts = key.split(".")[1:]
        node = base
        for i, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                where = ".".join(parts[:i]) or "(top)"
                allowed = sorted(node) if isinstance(node, dict) else []
                raise ValueError(f"parameter {key!r}: no key {part!r} under {where}; "
                                 f"allowed: {allowed}")
            if i == len(parts) - 1:
                node[part] = val
            else:
                node = node[part]
    try:
        return ControllerConfig.model_validate(base)
    except ValidationError as exc:
        raise ValueError(f"controller override {params}: {exc.errors()[0]['msg']}") from None


@dataclass(frozen=True)
class Run:
    """One cell of the grid."""

    scenario: str
    controller: str
    seed: int
    scale_current: float
    scale_wind: float
    scale_waves: float
    duration_s: float | None
    params: tuple[tuple[str, Any], ...]

    @property
    def run_id(self) -> str:
        key = json.dumps([self.scenario, self.controller, self.seed, self.scale_current,
                          self.scale_wind, self.scale_waves, self.duration_s,
                          list(self.params)], sort_keys=True, default=str)
        return hashlib.sha1(key.encode()).hexdigest()[:16]

    def key_row(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "scenario": self.scenario, "controller": self.controller,
                "seed": self.seed, "scale_current": self.scale_current,
                "scale_wind": self.scale_wind, "scale_waves": self.scale_waves,
                "duration_s": "" if self.duration_s is None else self.duration_s,
                "params": json.dumps(dict(self.params), sort_keys=True)}


def expand(spec: SweepSpec) -> list[Run]:
    """The grid's runs in a fixed order (scenario, controller, scale, params, seed)."""
    names = sorted(spec.params)
    combos = list(itertools.product(*(spec.params[n] for n in names))) if names else [()]
    runs = []
    for sc, ctrl, scale, combo, seed in itertools.product(
            spec.scenarios, spec.controllers, spec.scales, combos, spec.seeds):
        runs.append(Run(sc, ctrl, seed, scale.current, scale.wind, scale.waves,
                        spec.duration_s, tuple(zip(names, combo, strict=True))))
    return runs


_CFG_CACHE: dict[str, Any] = {}


def run_one(run: Run, cfg_path: str | None, code_version: str) -> dict[str, Any]:
    """Run one grid cell and return its table row. Never raises: an error becomes a row with
    ``status = error`` and the error text (last lines of the traceback)."""
    import socket

    row: dict[str, Any] = run.key_row()
    row.update(code_version=code_version, config=cfg_path or "config/explorer.yaml",
               worker=f"{socket.gethostname()}:{os.getpid()}")
    try:
        from autopilot.config import load_config
        from sitl.disturbance import scaled_config
        from sitl.scenarios import run_scenario

        key = cfg_path or ""
        if key not in _CFG_CACHE:
            _CFG_CACHE[key] = load_config(cfg_path)
        cfg = scaled_config(_CFG_CACHE[key], current=run.scale_current, wind=run.scale_wind,
                            waves=run.scale_waves)
        params = dict(run.params)
        overrides = {k: v for k, v in params.items() if k.startswith("controller.")}
        kw: dict[str, Any] = {k: params[k] for k in RUN_PARAMS if k in params
                              and params[k] is not None}
        if overrides:
            kw["controller_cfg"] = _controller_override(overrides)
        res = run_scenario(cfg, run.scenario, run.controller, seed=run.seed,
                           duration_s=run.duration_s, **kw)
        row.update(flatten_metrics(res.metrics))
        row["status"] = "ok"
        row["error"] = ""
    except Exception as exc:  # a failed run is a row, never fatal to the sweep
        tb = traceback.format_exc().strip().splitlines()
        row.update(status="error", error=f"{type(exc).__name__}: {exc} | " + " / ".join(tb[-3:]))
    row["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return row


def flatten_metrics(m: dict) -> dict[str, Any]:
    """The metric columns of a run_scenario result."""
    out: dict[str, Any] = {}
    for k, v in m.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                out[f"{k}_{k2}"] = v2
        else:
            out[k] = v
    out["held"] = not m["lost_track"]
    return {c: out.get(c, "") for c in METRIC_COLUMNS}


def code_version() -> str:
    """``git describe --always --dirty`` of this checkout, or ``unknown``."""
    try:
        r = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"],
                           cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                           timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return r.stdout.strip() or "unknown"


def read_table(path: str | Path) -> list[dict[str, str]]:
    """The rows of a sweep table (strings, as CSV keeps them); [] if the file does not exist."""
    p = Path(path)
    if not p.exists():
        return []
    with p.open(newline="") as f:
        return list(csv.DictReader(f))


def _prepare_table(path: Path) -> set[str]:
    """Keep the ``ok`` rows of an existing table (rewritten atomically), return their run_ids."""
    rows = read_table(path)
    if rows and list(rows[0]) != list(COLUMNS):
        raise SpecError(f"{path}: not a sweep table of this version (columns differ); "
                        "write to a new --out file")
    ok = [r for r in rows if r.get("status") == "ok"]
    if len(ok) != len(rows) or not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(ok)
        os.replace(tmp, path)
    return {r["run_id"] for r in ok}


def make_client(scheduler: str | None, n_workers: int):
    """A client of ``scheduler``, or of a new LocalCluster on 127.0.0.1 (its dashboard on
    127.0.0.1 at a free port); returns (client, cluster or None). Close both when done."""
    return _make_client(scheduler, n_workers)


def _make_client(scheduler: str | None, n_workers: int):
    from sitl.extras import require

    dd = require("dask.distributed", "sweeps on Dask", extra="study")
    Client, LocalCluster = dd.Client, dd.LocalCluster
    # distributed installs its own INFO handler on import: every worker start and stop, and at
    # shutdown a logged CommClosedError traceback, would be printed with the results. Follow
    # the command's own level instead (usv-sim: warning, -v for info).
    logging.getLogger("distributed").setLevel(logging.getLogger().getEffectiveLevel())

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    # dashboard_address=None does not switch the scheduler's HTTP server off
    # (dask/distributed#8136: it lands on :8787); keep it on loopback at a free port, so two
    # sweeps never collide and nothing listens beyond 127.0.0.1
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0", protocol="tcp",
                           worker_dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_sweep(spec: SweepSpec, out: str | Path, *, cfg_path: str | None = None,
              scheduler: str | None = None, n_workers: int = 2, progress: bool = True,
              runs: list[Run] | None = None, client=None) -> dict[str, Any]:
    """Run every grid cell not already ``ok`` in ``out``; append rows as they finish.

    ``runs`` replaces the spec's grid (the frontier builds its own); ``client`` is an open
    ``distributed.Client`` to use (and leave open) instead of making one.

    Returns a summary: ``done`` (new rows), ``skipped``, ``failed``, ``wall_s``,
    ``runs_per_min``, ``workers``.
    """
    from sitl.extras import require, tqdm

    as_completed = require("dask.distributed", "sweeps on Dask", extra="study").as_completed

    if not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    path = Path(out)
    done_ids = _prepare_table(path)
    runs = expand(spec) if runs is None else runs
    todo = [r for r in runs if r.run_id not in done_ids]
    version = code_version()
    cfg_abs = str(Path(cfg_path).resolve()) if cfg_path else None
    t0 = time.perf_counter()
    failed = done = 0
    workers = 0
    if todo:
        own = client is None
        if own:
            client, cluster = _make_client(scheduler, n_workers)
        try:
            workers = len(client.scheduler_info().get("workers", {}))
            futs = {client.submit(run_one, r, cfg_abs, version, pure=False,
                                  key=f"run-{r.run_id}-{time.time_ns()}"): r for r in todo}
            bar = tqdm(total=len(todo), desc=f"sweep {spec.name}", unit="run",
                       disable=not progress, smoothing=0.1)
            with path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=COLUMNS)
                for fut in as_completed(futs):
                    run = futs[fut]
                    try:
                        row = fut.result()
                    except Exception as exc:  # worker died, task lost: record, go on
                        row = run.key_row()
                        row.update(status="error", error=f"{type(exc).__name__}: {exc}",
                                   code_version=version, config=cfg_abs or "",
                                   finished_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                              time.gmtime()))
                    failed += row.get("status") != "ok"
                    done += 1
                    w.writerow({c: row.get(c, "") for c in COLUMNS})
                    f.flush()
                    bar.update(1)
            bar.close()
        finally:
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    wall = time.perf_counter() - t0
    return {"done": done, "skipped": len(runs) - len(todo), "failed": failed, "wall_s": wall,
            "runs_per_min": (done / wall * 60.0) if wall > 0 and done else 0.0,
            "workers": workers}


def as_number(v: str) -> float:
    """A CSV cell as a float (nan for empty)."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan
