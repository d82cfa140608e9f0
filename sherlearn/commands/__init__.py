"""One module per subcommand of the ``sherlearn`` CLI (see sherlearn/cli.py)."""
