"""The ``pivot`` command line (typer). Nothing imports this package."""
