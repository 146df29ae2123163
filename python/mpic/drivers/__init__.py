"""Drivers for real robots (and their simulators): the controller stack of the simulation in a
robot's own control loop.  :mod:`mpic.drivers.franka`: the Franka FR3 through pylibfranka.
A driver imports neither :mod:`mpic.sim` nor MuJoCo (an import contract checks it)."""
