"""`mjxplan scenes`: list the scene families and their parameters."""
import dataclasses
import json

ORDER = 10


def register(sub):
    p = sub.add_parser("scenes", help="list scene families and their parameters",
                       description="List the registered scene families with each parameter's default and meaning.")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from ..scenes import FAMILIES, family_params, get_family

    get_family("cleaning_robot")  # loads the built-in families
    if args.json:
        print(json.dumps({name: {f.name: {"default": None if f.default is dataclasses.MISSING else f.default,
                                          "help": f.metadata.get("help", "")} for f in family_params(name)}
                          for name in sorted(FAMILIES)}, indent=2))
        return 0
    console = Console()
    for name in sorted(FAMILIES):
        cls = FAMILIES[name]
        table = Table(title=f"{name}: {(cls.__doc__ or '').strip().splitlines()[0]}", title_justify="left")
        table.add_column("parameter (scene.<name>=...)")
        table.add_column("default")
        table.add_column("meaning")
        for f in family_params(name):
            default = "(required)" if f.default is dataclasses.MISSING else json.dumps(f.default)
            table.add_row(f.name, default, f.metadata.get("help", ""))
        console.print(table)
    return 0
