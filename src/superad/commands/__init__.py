"""The ``superad`` subcommands, one module each (``register(subparsers)`` sets the parser's ``func``)."""
