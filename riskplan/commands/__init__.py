"""One module per ``riskplan`` subcommand; each exposes ``add_parser(subparsers)``."""
