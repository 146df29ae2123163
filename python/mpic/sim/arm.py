"""Any serial arm from an MJCF or URDF file: the simulated plant and the controller model.

:class:`Arm` takes a model file (or a built-in name, :data:`mpic.assets.BUILTIN_ARMS`) and
an end-effector frame, and prepares, at load time and without touching the file, what
the simulation and the controller need:

* **Arm joints.** The hinge/slide joints on the kinematic chain from the world to the
  end-effector body, in chain order (n = their number).  Every other joint (e.g. gripper
  fingers) is removed, so those bodies become rigid parts of the tool; tendons, equality
  constraints and sensors are removed with them (the arm is a serial chain of
  torque-driven joints).  Free or ball joints on the chain are refused.
* **Torque actuators.** One ``motor`` (gear 1) per arm joint, control and force range =
  the torque limit.  Torque limits, in this order: the ``torque_limits`` argument, an
  existing motor on the joint (``ctrlrange`` x gear, or ``forcerange``), the joint's
  ``actuatorfrcrange``, the URDF ``<limit effort>``.  A file whose motors already are
  such motors (the bundled iiwa 14) keeps them.
* **Home posture.** ``home`` (keyframe name or n joint angles), else keyframe "home",
  else the first keyframe, else the zero pose clipped into the joint ranges with a margin
  (``HOME_MARGIN`` = 0.3 rad, at most a tenth of the range); stored as
  the keyframe "home" of the prepared model (it is the nullspace posture target).
* **End-effector site.** ``ee_frame`` names a site or a body (MJCF) / link (URDF);
  with an ``ee_offset`` a site ``mpic_ee`` is added there.
* **F/T sensing.** A force + torque sensor pair on a site of the tool body is used as
  is (iiwa: ``ft_site``).  Otherwise a site ``mpic_ft`` is added at the origin of the tool
  body (the rigid body after the last arm joint that carries the end effector, FR3: the
  hand) with the sensors ``mpic_ft_force``/``mpic_ft_torque``: they measure the wrench
  between the wrist and the whole tool, like a flange-mounted sensor.  When the end
  effector sits on the wrist link itself and one rigid body (with mass or geometry: a
  gripper fixed on the link) hangs on that link, that body is the tool, the sensor sits at
  its origin, and the controller's model leaves it out (it is measured); with none, a
  massless body ``mpic_tool`` is added at the end effector to carry the sensor; contacts
  of the wrist link's own geometry (and, with several bodies on it, theirs) are then not
  sensed (documented limitation, a warning names them).
* **Armature.** An arm joint with zero rotor armature gets ``min_armature`` (default
  0.01 kg m^2), the controller model gets the same value.
* **Joint friction.** Coulomb friction (``frictionloss``) of the arm joints is removed
  from the simulated plant unless ``friction="keep"``: torque interfaces such as Franka's
  FCI take link-side torques with gravity and friction compensated inside the robot, and
  the controller model has no Coulomb term (with the FR3 file's 0.25-1.14 Nm kept, a
  5 cm circle at 80 mm/s sticks: measured 69 mm error).  Viscous damping stays (the
  controller compensates it, :class:`mpic.model.robot_model.RobotModel`).
* **Collisions.** Robot geoms get contype 1 / conaffinity 0: they touch the environment
  (table, obstacle) but not each other.
* **Meshes.** Mesh files are looked up in the file's ``meshdir``, then ``meshes/`` and
  ``assets/`` beside the file; visual-only mesh geoms (no contact) on bodies with an
  explicit inertial are dropped unless ``visuals=True`` (they only cost compile time).
* **URDF.** MuJoCo reads the URDF with fixed links kept as bodies (``fusestatic`` off),
  visuals discarded; the controller model is then built by Pinocchio from the URDF
  itself, with the non-arm joints locked and frames added for the ee and sensor sites.

The controller model (:meth:`Arm.robot_model`) of an MJCF arm is built by Pinocchio from
the prepared model (written to a temporary MJCF file), so controller and plant agree up
to what the loop measures; the tool after the F/T sensor is taken out of it and the raw
sensor wrench is fed forward instead (see :meth:`mpic.model.robot_model.RobotModel.remove_payload`).
A separate controller file (``controller_model=``) may be given, e.g. a URDF of the same
arm; its end-effector frame must have the orientation of the simulated ee site.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from mpic.assets import IIWA14_XML
from mpic.sim.arm_files import (_HINGE, _QPOS_SIZE, _SLIDE, HOME_MARGIN, MIN_JOINTS,  # noqa: F401
                                 _carries_something, _load_spec, _quat_mat, _urdf_efforts,
                                 resolve_model)

__all__ = ["Arm", "load_arm", "resolve_model"]


class Arm:
    """A robot arm prepared for :func:`mpic.sim.scene.build_scene` and the controller.

    model: built-in name (``"iiwa14"``, ``"fr3"``, ``"fr3_urdf"``) or an MJCF/URDF path;
    ee_frame: site or body (MJCF) / link (URDF) of the end effector (default: the
        built-in's; required for a file);
    ee_offset: ee point in ``ee_frame`` [m]; home: keyframe name or n joint angles [rad];
    torque_limits: n values [Nm] (default: from the file, see the module docstring);
    min_armature: rotor inertia given to joints without one [kg m^2];
    visuals: keep visual-only mesh geoms; base_dir: for relative paths;
    friction: ``"compensated"`` (default: no Coulomb joint friction in the plant) or
        ``"keep"`` (the file's ``frictionloss``, unknown to the controller).

    Attributes: ``path``, ``name``, ``n``, ``joint_names``, ``ee_site``, ``ft_site``,
    ``ft_body`` (top body of the tool subtree), ``ft_force``/``ft_torque`` (sensor
    names), ``tau_max``, ``q_home``, ``q_lower``/``q_upper``, ``armature``,
    ``ee_home`` (world position of the ee at home [m]), ``lowest_home_z`` (lowest point
    of the ee and the tool's colliding geometry at home, world z [m]).
    """

    def __init__(self, model: str | os.PathLike = "iiwa14", ee_frame: str | None = None, *,
                 ee_offset: Sequence[float] | None = None, home=None,
                 torque_limits: Sequence[float] | None = None, min_armature: float = 0.01,
                 visuals: bool = False, base_dir: str | os.PathLike | None = None,
                 friction: str = "compensated", package_dirs: Sequence[str | os.PathLike] = (),
                 collision: str = "mesh"):
        path, ee_def, off_def, builtin = resolve_model(model, base_dir)
        self.path, self.builtin = path, builtin
        self.name = builtin or path.stem
        self.is_urdf = path.suffix.lower() == ".urdf"
        #: the URDF both models load (package:// and file:// resolved, meshes MuJoCo cannot
        #: read replaced; mpic.model.urdf), and the warnings of that preparation
        self.urdf, self.warnings = None, []
        if self.is_urdf:
            from mpic.model.urdf import prepare_urdf
            base = [Path(base_dir) / d if base_dir is not None and not Path(d).is_absolute() else d
                    for d in package_dirs]
            self.urdf = prepare_urdf(path, base, collision=collision)
            self.warnings = list(self.urdf.warnings)
        elif collision != "mesh":
            if collision != "none":
                raise ValueError(f"collision={collision!r}: expected 'mesh' or 'none'")
        self.collision = collision
        ee_frame = ee_def if ee_frame is None else ee_frame
        if ee_offset is None:
            ee_offset = off_def if ee_frame == ee_def else (0.0, 0.0, 0.0)
        off = np.asarray(ee_offset, float).reshape(-1)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ValueError(f"ee_offset={ee_offset!r}: need 3 finite numbers [m]")
        if friction not in ("compensated", "keep"):
            raise ValueError(f"friction={friction!r}: expected 'compensated' or 'keep'")
        self.friction = friction
        if not min_armature >= 0:
            raise ValueError(f"min_armature={min_armature!r}: must be >= 0 [kg m^2]")
        self.ee_frame, self.ee_offset = ee_frame, off
        spec = _load_spec(self.urdf.path if self.is_urdf else path)
        if ee_frame is None:
            raise ValueError(f"ee_frame: required for the model file {path.name} "
                             f"({self._frame_candidates(spec)})")
        if collision == "none" and not self.is_urdf:
            for g in spec.geoms:
                g.contype = g.conaffinity = 0
            self.warnings.append(f"{path.name}: collision geometry off (robot.collision: none): "
                                 "the arm has no contacts")
        self._prepare(spec, home, torque_limits, float(min_armature), bool(visuals))
        self._spec = spec
        self._robot_xml = None
        m = spec.copy().compile()
        if self._home_box is not None:
            # no home in the file: a well-conditioned posture near the zero pose (robot/home.py)
            from mpic.model.home import well_conditioned_home
            q = well_conditioned_home(m, self.ee_site, self.joint_names, self.q_home, *self._home_box)
            self.q_home = q
            key = next(k for k in spec.keys if k.name == "home")
            key.qpos = q.tolist()
            m = spec.copy().compile()
        self.mj_model = m   # the robot alone (no scene)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_forward(m, d)
        self.ee_home = d.site_xpos[m.site(self.ee_site).id].copy()
        # lowest point of the robot's colliding geometry at home (world z [m]), from the
        # geoms' bounding boxes: the scene puts the table below it
        low = self.ee_home[2]
        top = m.body(self.ft_body).id
        for g in range(m.ngeom):
            b = m.geom_bodyid[g]
            while b > 0 and b != top:
                b = m.body_parentid[b]
            if b == top and (m.geom_contype[g] or m.geom_conaffinity[g]):   # tool geoms
                R = d.geom_xmat[g].reshape(3, 3)
                c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
                low = min(low, d.geom_xpos[g, 2] + R[2] @ c - np.abs(R[2]) @ h)
        self.lowest_home_z = float(low)
        self.q_lower = np.array([m.jnt_range[m.joint(j).id][0] if m.jnt_limited[m.joint(j).id]
                                 else -np.inf for j in self.joint_names])
        self.q_upper = np.array([m.jnt_range[m.joint(j).id][1] if m.jnt_limited[m.joint(j).id]
                                 else np.inf for j in self.joint_names])

    # ------------------------------------------------------------------ preparation
    def _frame_candidates(self, spec) -> str:
        """The names an ee_frame may take in this file, for an error message."""
        names = [b.name for b in spec.bodies if b.name and b.name != "world"]
        if not self.is_urdf:
            names += [s.name for s in spec.sites if s.name]
        shown = ", ".join(names[:40]) + (" ..." if len(names) > 40 else "")
        return f"its {'links' if self.is_urdf else 'bodies and sites'}: {shown}"

    def _prepare(self, spec, home, torque_limits, min_armature, visuals):
        ee = self.ee_frame
        site = spec.site(ee)
        body = site.parent if site is not None else spec.body(ee)
        if body is None:
            kind = "link" if self.is_urdf else "site or body"
            raise ValueError(f"ee_frame={ee!r}: no such {kind} in {self.path.name} "
                             f"({self._frame_candidates(spec)})")
        chain = []          # bodies world -> ee body
        b = body
        while b is not None and b.name != "world" and b != spec.worldbody:
            chain.append(b)
            b = b.parent
        chain.reverse()
        arm_joints = []
        for b in chain:
            for j in b.joints:
                if j.type not in (_HINGE, _SLIDE):
                    raise ValueError(f"{self.path.name}: joint {j.name!r} on the arm chain is a "
                                     f"{j.type.name}; only hinge/slide joints are supported")
                arm_joints.append(j)
        if not arm_joints:
            raise ValueError(f"ee_frame={ee!r}: no joint between the world and it")
        if len(arm_joints) < MIN_JOINTS:
            raise ValueError(f"ee_frame={ee!r}: {len(arm_joints)} joint(s) between the world and it "
                             f"({', '.join(j.name for j in arm_joints)}); the 6-D task needs an arm of "
                             f"at least {MIN_JOINTS}")
        for i, j in enumerate(arm_joints):
            if not j.name:
                j.name = f"mpic_joint{i + 1}"
        names = [j.name for j in arm_joints]
        self.joint_names = tuple(names)
        self.n = n = len(names)

        # --- home posture: read the keyframe before any joint is removed
        self._home_box = None          # set when the home is the default (no keyframe, no home=)
        adr, a = {}, 0
        for j in spec.joints:
            adr[j.name] = a
            a += _QPOS_SIZE[j.type]
        keys = list(spec.keys)
        if home is None or isinstance(home, str):
            key = None
            if isinstance(home, str):
                key = next((k for k in keys if k.name == home), None)
                if key is None:
                    raise ValueError(f"home={home!r}: no such keyframe (keyframes: "
                                     f"{[k.name for k in keys]})")
            elif keys:
                key = next((k for k in keys if k.name == "home"), keys[0])
            if key is not None and len(key.qpos) >= a:
                q_home = np.array([key.qpos[adr[nm]] for nm in names], float)
            else:
                # the zero pose, kept HOME_MARGIN (or a tenth of the range) inside the joint
                # limits: a joint of the zero pose at its limit (the FR3's elbow and wrist) would
                # start the task against the limit, which the impedance law does not know about
                # (measured on fr3.urdf: 10.8 mm tracking error on the circle task at the
                # limit, 0.2 mm with the margin)
                q_home = np.zeros(n)
                self._home_box = (np.full(n, -np.inf), np.full(n, np.inf))
                for i, j in enumerate(arm_joints):
                    lo, hi = j.range
                    if hi > lo and j.limited != mujoco.mjtLimited.mjLIMITED_FALSE:
                        mg = min(HOME_MARGIN, 0.1 * (hi - lo))
                        q_home[i] = min(max(0.0, lo + mg), hi - mg)
                        self._home_box[0][i], self._home_box[1][i] = lo + mg, hi - mg
        else:
            q_home = np.asarray(home, float).reshape(-1)
            if q_home.shape != (n,) or not np.all(np.isfinite(q_home)):
                raise ValueError(f"home: need {n} finite joint angles [rad] (joints {names}), "
                                 f"got {list(np.atleast_1d(home))}")
        self.q_home = q_home

        # --- torque limits
        if torque_limits is not None:
            tau = np.asarray(torque_limits, float).reshape(-1)
            if tau.shape != (n,) or not np.all(tau > 0):
                raise ValueError(f"torque_limits: need {n} values > 0 [Nm], got {list(tau)}")
        else:
            eff = _urdf_efforts(self.path) if self.is_urdf else {}
            tau = np.full(n, np.nan)
            for i, j in enumerate(arm_joints):
                for act in spec.actuators:
                    if act.target != j.name or act.trntype != mujoco.mjtTrn.mjTRN_JOINT:
                        continue
                    g = abs(act.gear[0]) or 1.0
                    motor = act.gaintype == mujoco.mjtGain.mjGAIN_FIXED and \
                        act.biastype == mujoco.mjtBias.mjBIAS_NONE
                    if act.forcerange[1] > act.forcerange[0] and \
                            act.forcelimited != mujoco.mjtLimited.mjLIMITED_FALSE:
                        tau[i] = min(abs(act.forcerange[0]), abs(act.forcerange[1]))
                    elif motor and act.ctrlrange[1] > act.ctrlrange[0]:
                        tau[i] = g * min(abs(act.ctrlrange[0]), abs(act.ctrlrange[1]))
                if np.isnan(tau[i]) and j.actfrcrange[1] > j.actfrcrange[0]:
                    tau[i] = min(abs(j.actfrcrange[0]), abs(j.actfrcrange[1]))
                if np.isnan(tau[i]) and eff.get(j.name, 0) > 0:
                    tau[i] = eff[j.name]
            bad = [names[i] for i in range(n) if not tau[i] > 0]
            if bad:
                raise ValueError(f"{self.path.name}: no torque limit for joints {bad} in the file "
                                 "(actuator ctrlrange/forcerange, joint actuatorfrcrange, URDF "
                                 "effort); pass torque_limits (robot.torque_limits in a task file) [Nm]")
        self.tau_max = tau

        # --- remove everything that is not the torque-driven serial chain
        keep_motors = len(spec.actuators) == n and all(
            act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.target == nm
            and act.gaintype == mujoco.mjtGain.mjGAIN_FIXED and act.gainprm[0] == 1
            and act.biastype == mujoco.mjtBias.mjBIAS_NONE and act.gear[0] == 1
            for act, nm in zip(spec.actuators, names))
        for e in list(spec.equalities) + list(spec.tendons):
            spec.delete(e)
        if not keep_motors:
            for act in list(spec.actuators):
                spec.delete(act)
        for k in keys:
            spec.delete(k)
        for j in list(spec.joints):
            if j.name not in names:
                spec.delete(j)
        for i, j in enumerate(arm_joints):
            if j.armature <= 0:
                j.armature = min_armature
            if self.friction == "compensated":
                j.frictionloss = 0.0
        self.armature = np.array([j.armature for j in arm_joints], float)
        spec.add_key(name="home", qpos=q_home.tolist())
        if not keep_motors:
            for i, nm in enumerate(names):
                t = float(tau[i])
                spec.add_actuator(name=f"mpic_motor{i + 1}", target=nm,
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0],
                                  ctrlrange=[-t, t], ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                                  forcerange=[-t, t], forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE)

        # --- end-effector site
        off = self.ee_offset
        if site is not None and not np.any(off):
            self.ee_site = site.name
        else:
            pos, quat = np.zeros(3), np.array([1.0, 0, 0, 0])
            if site is not None:
                quat = np.asarray(site.quat, float)
                pos = np.asarray(site.pos, float) + _quat_mat(quat) @ off
            else:
                pos = off.copy()
            body.add_site(name="mpic_ee", pos=pos.tolist(), quat=quat.tolist(), size=[0.004] * 3,
                          group=4)
            self.ee_site = "mpic_ee"

        # --- F/T sensor on the tool body
        wrist_i = max(i for i, b in enumerate(chain) if len(b.joints))
        tool = chain[wrist_i + 1] if wrist_i + 1 < len(chain) else None
        if tool is None:
            # the ee is on the wrist link: a rigid body fixed on it (a gripper: its own joints
            # are removed above) is the tool, and the F/T sensor goes between the two, at the
            # tool's origin (its mounting flange), so that the sensor measures it and the
            # controller's model leaves it out (robot_model)
            carried = [c for c in body.bodies if _carries_something(c)]
            if len(carried) == 1:
                tool = carried[0]
            elif carried:
                self.warnings.append(
                    f"{self.path.name}: the ee link {body.name!r} carries {len(carried)} rigid bodies "
                    f"({', '.join(c.name for c in carried)}): they stay in the controller's model, but "
                    "their contacts are not measured (no F/T sensor between them and the wrist)")
        ft = None
        sensors = list(spec.sensors)
        if tool is not None:
            for sf in sensors:
                if sf.type != mujoco.mjtSensor.mjSENS_FORCE:
                    continue
                st = next((s for s in sensors if s.type == mujoco.mjtSensor.mjSENS_TORQUE
                           and s.objname == sf.objname), None)
                sobj = spec.site(sf.objname)
                if st is not None and sobj is not None and sobj.parent.name == tool.name:
                    ft = (sobj.name, sf.name, st.name)
                    break
        for s in sensors:
            if ft is None or s.name not in ft[1:]:
                spec.delete(s)
        if ft is None:
            if tool is None:
                # the ee is on the wrist link: a massless tool body carries the sensor
                ee_s = spec.site(self.ee_site)
                tool = body.add_body(name="mpic_tool", pos=list(ee_s.pos), quat=list(ee_s.quat))
            tool.add_site(name="mpic_ft", pos=[0, 0, 0], size=[0.004] * 3, group=4)
            spec.add_sensor(name="mpic_ft_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname="mpic_ft")
            spec.add_sensor(name="mpic_ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname="mpic_ft")
            ft = ("mpic_ft", "mpic_ft_force", "mpic_ft_torque")
        self.ft_site, self.ft_force, self.ft_torque = ft
        self.ft_body = tool.name
        self.wrist_body = chain[wrist_i].name

        # --- geoms: robot touches the environment only; visual-only meshes dropped
        used = set()
        for g in list(spec.geoms):
            if g.contype == 0 and g.conaffinity == 0:
                if not visuals and g.type == mujoco.mjtGeom.mjGEOM_MESH and g.parent.explicitinertial:
                    spec.delete(g)
                    continue
            else:
                g.contype, g.conaffinity = 1, 0
            if g.type == mujoco.mjtGeom.mjGEOM_MESH:
                used.add(g.meshname)
        for me in list(spec.meshes):
            if me.name not in used:
                spec.delete(me)

    # ------------------------------------------------------------------ products
    def spec(self) -> mujoco.MjSpec:
        """A fresh copy of the prepared robot's MjSpec (the scene adds to it)."""
        return self._spec.copy()

    def _controller_xml(self) -> Path:
        if self._robot_xml is None:
            d = Path(tempfile.mkdtemp(prefix="mpic_arm_"))
            p = d / f"{self.name}_prepared.xml"
            p.write_text(self._spec.copy().to_xml())
            self._robot_xml = p
        return self._robot_xml

    def robot_model(self, controller_model: str | os.PathLike | None = None,
                    ee_frame: str | None = None, ee_offset: Sequence[float] | None = None,
                    *, base_dir=None, **kw):
        """The controller-side :class:`mpic.model.robot_model.RobotModel`.

        Default: Pinocchio reads the prepared model (MJCF arm) or the URDF itself (URDF
        arm); the tool after the F/T sensor is removed from it (payload_removed, raw
        sensor wrench fed forward).  ``controller_model``: another MJCF/URDF file of the
        same arm (n joints in the same order) with its ``ee_frame`` (+ ``ee_offset``)
        at the simulated ee point; such a model is taken to end at the sensor (no tool).
        Extra keywords go to RobotModel (``task_origin``, ...)."""
        import pinocchio as pin

        from mpic.model.robot_model import RobotModel
        from mpic.model.tool import payload_inertia

        kw.setdefault("torque_limits", self.tau_max)
        kw.setdefault("armature", self.armature)
        m = self.mj_model
        X = self.site_in_site(self.ee_site, self.ft_site)       # ft site in the ee frame
        if controller_model is None and not self.is_urdf:
            if (self.builtin == "iiwa14" and Path(self.path).resolve() == IIWA14_XML.resolve()
                    and not self.ee_site.startswith("mpic_")):
                path = IIWA14_XML         # the file itself: exactly the model used so far
            else:
                path = self._controller_xml()
            rm = RobotModel(path, self.ee_site, sensor_frame=self.ft_site, **kw)
            rm.remove_payload(payload_inertia(m, self.ft_body, self.wrist_body))
            return rm
        if controller_model is None:       # URDF arm: Pinocchio reads the (prepared) URDF
            path, ee, off, tool_in_model = self.urdf.path, self.ee_frame, self.ee_offset, True
        else:
            path, ee, off, _ = resolve_model(controller_model, base_dir)
            if ee_frame is not None:
                ee = ee_frame
            if ee is None:
                raise ValueError("controller ee_frame: required for the controller model file")
            off = np.zeros(3) if ee_offset is None else np.asarray(ee_offset, float).reshape(3)
            tool_in_model = False
        pm = (pin.buildModelFromUrdf(str(path)) if path.suffix.lower() == ".urdf"
              else pin.buildModelFromMJCF(str(path)))
        jn = [pm.names[i] for i in range(1, pm.njoints)]
        lock = [pm.getJointId(nm) for nm in jn if nm not in self.joint_names]
        if len(jn) - len(lock) != self.n:
            lock = [pm.getJointId(nm) for nm in jn[self.n:]]   # other names: by order
        if lock:
            pm = pin.buildReducedModel(pm, lock, pin.neutral(pm))
        if pm.nv != self.n:
            raise ValueError(f"controller model {path.name}: {pm.nv} joints, the arm has {self.n}")
        from mpic.model.robot_model import frame_id
        fi = frame_id(pm, ee, f"controller ee_frame (in {path.name})")
        f = pm.frames[fi]
        X_ee = f.placement * pin.SE3(np.eye(3), np.asarray(off, float))
        pm.addFrame(pin.Frame("mpic_ee", f.parentJoint, fi, X_ee, pin.FrameType.OP_FRAME))
        X_ft = X_ee * pin.SE3(X[0], X[1])
        pm.addFrame(pin.Frame("mpic_ft", f.parentJoint, fi, X_ft, pin.FrameType.OP_FRAME))
        kw.setdefault("damping", np.asarray(m.dof_damping, float))
        rm = RobotModel(path, "mpic_ee", sensor_frame="mpic_ft", model=pm, **kw)
        if tool_in_model:
            # the tool's inertia in the frame of the joint carrying it
            I = payload_inertia(m, self.ft_body, self.wrist_body)
            X_j = rm.model.frames[rm.fid].placement * pin.SE3(*self.site_in_body(self.ee_site)).inverse()
            rm.remove_payload(X_j.act(I))
        else:
            rm.payload_removed = True
        return rm

    def model_check(self, configurations: int = 3, seed: int = 0) -> dict:
        """The simulated plant (MuJoCo) against the controller's model (Pinocchio, with the
        tool, before it is taken out) at ``configurations`` seeded joint states near home:
        the largest relative differences of M(q) (+ armature), C(q, dq) dq + G(q) and the
        world-aligned ee Jacobian, as {"M": .., "bias": .., "J": ..} (relative to the largest
        entry of MuJoCo's). Both come from the same prepared file, so they should agree to
        round-off; a difference names what the two parsers read differently."""
        import pinocchio as pin

        from mpic.model.robot_model import RobotModel

        src = self.urdf.path if self.is_urdf else self._controller_xml()
        pm = pin.buildModelFromUrdf(str(src)) if self.is_urdf else pin.buildModelFromMJCF(str(src))
        lock = [pm.getJointId(pm.names[i]) for i in range(1, pm.njoints) if pm.names[i] not in self.joint_names]
        if lock:
            pm = pin.buildReducedModel(pm, lock, pin.neutral(pm))
        ee, off = (self.ee_frame, self.ee_offset) if self.is_urdf else (self.ee_site, np.zeros(3))
        from mpic.model.robot_model import frame_id
        if not pm.existFrame(ee):
            return {}
        fi = frame_id(pm, ee)
        f = pm.frames[fi]
        pm.addFrame(pin.Frame("mpic_check_ee", f.parentJoint, fi,
                              f.placement * pin.SE3(np.eye(3), np.asarray(off, float)), pin.FrameType.OP_FRAME))
        rm = RobotModel(src, "mpic_check_ee", model=pm, armature=self.armature)
        m = self.mj_model
        d = mujoco.MjData(m)
        sid = m.site(self.ee_site).id
        rng = np.random.default_rng(seed)
        worst = {"M": 0.0, "bias": 0.0, "J": 0.0}
        lo = np.where(np.isfinite(self.q_lower), self.q_lower, -np.pi)
        hi = np.where(np.isfinite(self.q_upper), self.q_upper, np.pi)
        for _ in range(configurations):
            q = np.clip(self.q_home + rng.normal(0.0, 0.3, self.n), lo, hi)
            dq = rng.normal(0.0, 0.5, self.n)
            d.qpos[:], d.qvel[:] = q, dq
            mujoco.mj_forward(m, d)
            M = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, M)
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            rm.update(q, dq)
            for key, a, b in (("M", M, rm.M), ("bias", d.qfrc_bias, rm.nle), ("J", np.vstack([jp, jr]), rm.J)):
                worst[key] = max(worst[key], float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-12)))
        return worst

    def site_in_site(self, a: str, b: str):
        """(R, p): pose of site b in the frame of site a (both rigid on one body chain)."""
        m = self.mj_model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        Ra, pa = d.site_xmat[m.site(a).id].reshape(3, 3), d.site_xpos[m.site(a).id]
        Rb, pb = d.site_xmat[m.site(b).id].reshape(3, 3), d.site_xpos[m.site(b).id]
        return Ra.T @ Rb, Ra.T @ (pb - pa)

    def site_in_body(self, site: str, body: str | None = None):
        """(R, p): pose of a site in the frame of ``body`` (default: the wrist body)."""
        m = self.mj_model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        b = m.body(self.wrist_body if body is None else body).id
        Rb, pb = d.xmat[b].reshape(3, 3), d.xpos[b]
        Rs, ps = d.site_xmat[m.site(site).id].reshape(3, 3), d.site_xpos[m.site(site).id]
        return Rb.T @ Rs, Rb.T @ (ps - pb)

    def __repr__(self):
        return (f"Arm({self.name!r}, n={self.n}, ee={self.ee_site!r}, ft={self.ft_site!r} on "
                f"{self.ft_body!r}, tau_max={np.round(self.tau_max, 1).tolist()})")


_CACHE: dict = {}


def load_arm(model: str | os.PathLike = "iiwa14", ee_frame: str | None = None, **kw) -> Arm:
    """Cached :class:`Arm` (same arguments -> same object; the file's mtime is part of the key)."""
    path, *_ = resolve_model(model, kw.get("base_dir"))
    search = ()
    if path.suffix.lower() == ".urdf":     # package:// lookups depend on the environment too
        from mpic.model.urdf import package_search_path
        search = tuple(str(d) for d in package_search_path(kw.get("package_dirs", ())))
    key = (str(path), path.stat().st_mtime, ee_frame, search,
           repr({k: (np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray)) else v)
                 for k, v in sorted(kw.items())}))
    if key not in _CACHE:
        _CACHE[key] = Arm(model, ee_frame, **kw)
    return _CACHE[key]
