"""One module per ``nspi`` subcommand; each defines ``register(subparsers)``."""
