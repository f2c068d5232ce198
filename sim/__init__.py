"""The simulated rig: contact model, emulated UR10 controller, emulated TakkTile board; and the
synthetic trials and ROS bags that tests and benchmarks build (`sim.synthetic`, `sim.bagbuilder`)."""
