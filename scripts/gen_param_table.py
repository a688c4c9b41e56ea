"""Write the parameter table of docs/mavlink.md from the registry (autopilot/vehicle/param_table).

    .venv/bin/python scripts/gen_param_table.py          # rewrite the table in docs/mavlink.md
    .venv/bin/python scripts/gen_param_table.py --check  # exit 1 if the committed table is stale

The table sits between the ``<!-- BEGIN PARAMS -->`` and ``<!-- END PARAMS -->`` markers;
tests/test_params.py runs ``--check`` so the docs cannot drift from the code.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from autopilot.config import load_config
from autopilot.vehicle.param_table import ParamTable, explorer_source

DOC = Path(__file__).resolve().parent.parent / "docs" / "mavlink.md"
BEGIN, END = "<!-- BEGIN PARAMS -->", "<!-- END PARAMS -->"


def _num(x: float) -> str:
    return f"{x:g}"


def table_markdown() -> str:
    cfg = load_config()
    table = ParamTable([explorer_source(cfg)])
    src = table.sources[0]
    rows = [
        "| # | name | type | range | default | unit | config key | meaning |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, spec in enumerate(table.registry):
        b = src.bindings[spec.name]
        rows.append(
            f"| {i} | `{spec.name}` | {spec.type_name} | {spec.range_text()} | "
            f"{_num(table.get(spec.name))} | {spec.units} | `{'.'.join(b.path)}` | "
            f"{spec.description} |"
        )
    return "\n".join(rows)


def render(doc_text: str) -> str:
    head, sep, rest = doc_text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f"{DOC}: markers {BEGIN} / {END} not found")
    return f"{head}{BEGIN}\n{table_markdown()}\n{END}{tail}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the table is current")
    a = ap.parse_args()
    text = DOC.read_text(encoding="utf-8")
    new = render(text)
    if a.check:
        if new != text:
            print(f"{DOC}: parameter table is stale; run scripts/gen_param_table.py",
                  file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
