"""The simulated rig: contact model, emulated UR10 controller, emulated TakkTile board."""
