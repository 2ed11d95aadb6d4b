"""Census of a folder of Kautham demo problems: robots, base kinds, planner, parameters, time limit, and
whether mjxplan supports each (by the planner catalogue of `mjxplan solve --list-planners` and, unless
--no-load, by loading the file with the project's reader).

    python benchmarks/kautham_census.py [FOLDER ...] [--no-load] [--markdown]

Default folders: ../shared/kautham and ../shared/kautham-more. Prints one row per XML file and a final
tally of the classes (supported, or why not), largest first. Nothing is solved and nothing is written.
"""
from __future__ import annotations

import argparse
import collections
import logging
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's mjxplan
DEFAULT = [ROOT.parent / "shared" / "kautham", ROOT.parent / "shared" / "kautham-more"]
_TIME = "max planning time"


def xml_files(folders) -> list[Path]:
    out = []
    for d in folders:
        for p in sorted(Path(d).rglob("*.xml")):
            parts = set(p.relative_to(d).parts)
            if not ({"models", "controls"} & parts or p.name.startswith(".")):
                out.append(p)
    return out


def supported_planners() -> dict[str, str]:
    """Kautham planner name -> how mjxplan runs it (the catalogue of `mjxplan solve --list-planners`)."""
    from mjxplan.kautham.catalog import catalog

    return {r["kautham"]: r["note"] for r in catalog() if not r["runs"].startswith("not supported")}


def _base_kinds(scene) -> str:
    k = scene.meta.get("kautham") or {}
    sp = k.get("space") or {}
    if sp.get("kind") == "multi":
        kinds = [(p["base"] or "fixed") + (f"+{len(p['joints'])}j" if p["joints"] else "") for p in sp["parts"]]
    else:
        kinds = [sp.get("kind", "?") if sp.get("kind") != "joints" else f"fixed+{len(sp.get('joints', []))}j"]
    return ", ".join(kinds)


def census_row(p: Path, planners: dict[str, str], load: bool = True) -> dict:
    """One file's facts and its class ("supported", or the first reason it is not)."""
    from mjxplan.errors import UserError
    from mjxplan.formats.models import safe_parse_xml
    from mjxplan.kautham.reading import _read_planner

    row = {"file": str(p), "robots": None, "bases": "", "planner": "", "params": {}, "time": None, "class": ""}
    try:
        root = safe_parse_xml(p, what="problem XML")
    except UserError as e:
        row["class"] = f"unreadable XML: {str(e).splitlines()[0][:80]}"
        return row
    if root.tag != "Problem":
        row["class"] = f"not a problem (<{root.tag}>)"
        return row
    row["robots"] = len(root.findall("Robot"))
    try:
        planner = _read_planner(root, str(p))
    except UserError as e:
        row["class"] = f"planner unreadable: {str(e).splitlines()[0][:80]}"
        return row
    row["planner"] = planner.get("name", "")
    params = {k: v for k, v in (planner.get("parameters") or {}).items()}
    row["time"] = next((v for k, v in params.items() if k.lstrip("_").strip().lower() == _TIME), None)
    row["params"] = {k: v for k, v in params.items() if k.lstrip("_").strip().lower() != _TIME}
    if row["planner"] not in planners:
        row["class"] = f"planner {row['planner'] or '(none)'} not supported"
    if load:
        from mjxplan.kautham import problem_file

        try:
            scene = problem_file.load(p)
            row["bases"] = _base_kinds(scene)
        except UserError as e:
            row["class"] = row["class"] or f"load: {_reason(str(e))}"
        except Exception as e:  # noqa: BLE001  (a traceback is a bug: counted as its own class)
            row["class"] = row["class"] or f"load BUG {type(e).__name__}"
    if not row["class"]:
        note = planners.get(row["planner"], "")
        row["class"] = "supported (substitute planner)" if note.startswith("substitute") else "supported"
    return row


def _reason(msg: str) -> str:
    """The message without the file name and line numbers, so that equal causes tally together."""
    import re

    first = msg.splitlines()[0]
    first = first.split(": ", 1)[1] if first.count(": ") and first.split(": ", 1)[0].endswith(".xml") else first
    return re.sub(r"line \d+: ", "", first)[:90]


def tally(rows) -> list[tuple[str, int]]:
    c = collections.Counter(r["class"] for r in rows if not r["class"].startswith("not a problem"))
    return c.most_common()


def format_rows(rows, markdown: bool = False) -> str:
    lines = []
    if markdown:
        lines += ["| file | robots | bases | planner | parameters | time (s) | class |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        rel = r["file"].split("demos/", 1)[-1]
        params = "; ".join(f"{k}={v}" for k, v in r["params"].items())
        params = params.replace("|", "\\|") if markdown else params
        cells = [rel, "" if r["robots"] is None else str(r["robots"]), r["bases"], r["planner"], params,
                 "" if r["time"] is None else str(r["time"]), r["class"]]
        lines.append("| " + " | ".join(cells) + " |" if markdown else "  ".join(cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path, default=[d for d in DEFAULT if d.is_dir()])
    ap.add_argument("--no-load", action="store_true", help="read the XML only (no models, fast)")
    ap.add_argument("--markdown", action="store_true", help="a Markdown table")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    planners = supported_planners()
    rows = [census_row(p, planners, load=not args.no_load) for p in xml_files(args.folders)]
    print(format_rows(rows, args.markdown))
    print("\ntally (problem files):")
    for cls, n in tally(rows):
        print(f"  {n:4d}  {cls}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
