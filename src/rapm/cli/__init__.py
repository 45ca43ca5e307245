"""The ``rapm`` command line: one module per subcommand, each with ``register(sub)``."""
