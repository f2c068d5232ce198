"""Device drivers, buffering handlers, the synchronising loop and `slipkit record`."""
