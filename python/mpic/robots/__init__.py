"""Drivers for real robots (and their simulators): the simulation's controller stack in a
robot's own control loop.  :mod:`mpic.robots.franka`: Franka FR3 through pylibfranka."""
