"""`mjxplan generate`: a dataset of expert paths from a config (mjxplan.generate)."""
from __future__ import annotations

import argparse

ORDER = 20


class _Help(argparse.Action):
    """--help with the config keys; built on demand so other subcommands stay quick to start."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from ..generate import help_text

        parser.epilog = "configuration keys (key=value; dotted for nested fields), default and meaning:\n" + help_text()
        parser.print_help()
        parser.exit()


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "generate", help="generate a dataset of expert paths", add_help=False,
        description="Generate (or complete, when rerun on an interrupted output) a dataset of collision-free "
                    "expert paths for random environments of a scene family. The config is the defaults, then "
                    "--config FILE (new keys or the seed tool's legacy keys), then key=value overrides.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-h", "--help", action=_Help, help="show this help, with every config key, and exit")
    p.add_argument("--config", metavar="FILE", help="JSON config file")
    p.add_argument("--out", default="dataset", metavar="DIR", help="dataset directory (default: dataset)")
    p.add_argument("--overwrite", action="store_true", help="replace a dataset made with a different config")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary table")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides, e.g. expert.planner=RRTstar")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..generate import generate, load_config

    cfg = load_config(args.config, args.overrides)
    ds = generate(cfg, out=args.out, overwrite=args.overwrite, progress=not args.quiet)
    return 0 if ds.complete else 1
