"""The `ugw` command line: one module per subcommand and the dispatcher."""
