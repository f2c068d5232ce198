"""One module per `slipkit` command; each exposes `register(app)`."""
