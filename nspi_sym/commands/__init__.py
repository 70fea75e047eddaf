"""One module per ``nspi`` subcommand; each defines ``register(subparsers)``, which
:mod:`nspi_sym.cli` calls. The top layer: it may import every other subpackage, and nothing
but the CLI imports it.
"""
