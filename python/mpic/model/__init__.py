"""Robot models: the controller's Pinocchio model (:mod:`mpic.model.robot_model`, MuJoCo-free) and
any-arm loading with its MuJoCo plant (:mod:`mpic.model.arm`, :mod:`mpic.model.urdf`,
:mod:`mpic.model.home`; the ``sim`` extra).  Import the module you need: this package imports
none of them, so that a robot driver can use the Pinocchio model without MuJoCo."""
