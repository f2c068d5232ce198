"""`python -m slipkit` runs the command line."""

from slipkit.cli import main

main()
