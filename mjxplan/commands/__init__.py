"""CLI subcommands, one module each (see mjxplan.cli)."""
