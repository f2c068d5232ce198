"""The slipkit command line: assembles each package's commands."""
