"""Commands: the stick-mj command line and what its subcommands run."""
