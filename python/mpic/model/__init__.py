"""Robot models: the controller's Pinocchio model (:mod:`mpic.model.robot_model`, MuJoCo-free), the
URDF preparation (:mod:`mpic.model.urdf`) and the MuJoCo helpers the arm loader uses
(:mod:`mpic.model.home`, :mod:`mpic.model.tool`; the ``sim`` extra).  The MuJoCo plant of any arm
is in the simulation layer (:mod:`mpic.sim.arm`; ``mpic.model.arm`` is its former name).  Import
the module you need: this package imports none of them, so that a robot driver can use the
Pinocchio model without MuJoCo."""
