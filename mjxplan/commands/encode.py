"""`mjxplan encode DATASET --format mpnet --out DIR [key=value ...]`."""
from __future__ import annotations

ORDER = 40


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "encode", help="encode a dataset for a learning method (mpnet, native, or a plug-in)",
        description="Encode a generated dataset into a training format. Options are key=value "
                    "(values parsed as JSON when they look like it); --list shows formats and options.")
    p.add_argument("dataset", nargs="?", help="dataset directory (with manifest.json)")
    p.add_argument("--format", "-f", default="mpnet",
                   help="encoder: a registered name, an entry point, or module:Class (default mpnet)")
    p.add_argument("--out", "-o", help="output directory")
    p.add_argument("--list", action="store_true", help="list the encoders and their options, then exit")
    p.add_argument("options", nargs="*", metavar="key=value", help="encoder options")
    p.set_defaults(func=run)
    # key=value options may follow --out, but argparse fills positionals only where they first
    # appear: parse this subcommand intermixed (the top-level parser calls its parse_known_args)
    plain = p.parse_known_args

    def intermixed(args=None, namespace=None):
        p.parse_known_args = plain  # parse_known_intermixed_args calls it in turn
        try:
            return p.parse_known_intermixed_args(args, namespace)
        finally:
            p.parse_known_args = intermixed

    p.parse_known_args = intermixed

def run(args) -> int:
    from ..codecs import encode, encoder_names, get_encoder
    from ..config import help_text, parse_value
    from ..errors import UserError

    if args.list:
        for name in encoder_names():
            cls = get_encoder(name)
            print(f"{name}: {(cls.__doc__ or '').strip().splitlines()[0] if cls.__doc__ else ''}")
            if getattr(cls, "Options", None) is not None:
                print(help_text(cls.Options))
        return 0
    words = ([args.dataset] if args.dataset else []) + list(args.options)
    plain = [w for w in words if "=" not in w]
    if len(plain) != 1 or not args.out:
        raise UserError("encode needs one DATASET, --out DIR and options as key=value")
    dataset = plain[0]
    opts = {}
    for item in (w for w in words if "=" in w):
        key, eq, text = item.partition("=")
        if not eq or not key:
            raise UserError(f"option {item!r} is not of the form key=value")
        opts[key.strip()] = parse_value(text)
    out = encode(dataset, args.format, args.out, **opts)
    print(f"wrote {args.format} encoding to {out}")
    return 0
