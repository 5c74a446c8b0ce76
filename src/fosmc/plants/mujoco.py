"""The robot on a physics engine: an MJCF model generated from `RobotParams`, driven on MuJoCo.

fosmc's own plant (:class:`fosmc.robot.DifferentialDrive`) *assumes* the nonholonomic
constraint (2.2): the wheels never slip. Here nobody assumes it. The robot is a rigid
chassis on a free joint, two wheels on hinge joints driven by torque motors and two casters,
all resting on a floor under gravity; the wheels roll, or slip, because of contact friction
that MuJoCo computes. With ample grip this must reproduce the model (the tests hold it to a
tolerance that shrinks with the time step); with a realistic grip it shows which controller
asks the floor for more traction than friction gives.

The robot (one MJCF per run, built from the *true* robot: nominal × (1 + mismatch))
--------------------------------------------------------------------------------------
* **Chassis**: a free body whose frame sits at the axle midpoint at wheel-centre height,
  x forward, y to the left. Its mass and yaw inertia are what is left of m and I once the
  wheels and casters are counted, so that the **whole robot has mass m and yaw inertia I
  about the axle midpoint** (checked from MuJoCo's joint-space mass matrix, ``mj_fullM``, in
  the tests). Its centre of mass sits ``com_offset`` ahead of the axle, at axle height.
* **Wheels**: ``wheel_mass`` each (part of m) with spin inertia ``wheel_spin_inertia`` (a
  uniform disc, m_w r_w²/2, by default). The spin inertia is physics the (v, ω) model leaves
  out: it adds 2 J/r_w² to the mass and 2 J R²/r_w² to the yaw inertia the motors accelerate
  (0.8 % and 0.4 % with the defaults on the paper robot). The collision shape is a **sphere**
  of the wheel radius: one contact point under the hub, exactly where a thin wheel touches,
  with a normal that does not depend on chassis roll (a MuJoCo cylinder lying on a plane gives
  an edge contact that chatters between points).
* **Casters**: frictionless spheres (``condim = 1``) ``caster_distance`` ahead of and behind the
  axle, each on a **preloaded vertical spring** (a slide joint with stiffness and damping). Four
  rigid contacts on a rigid body share the weight in a way set by MuJoCo's contact softness
  (the default puts ~60 % on the casters), and a caster gap lets the chassis pitch and bounce
  under the wheel-torque reaction; a sprung caster fixes both: the casters carry
  ``caster_share`` of the weight (spring preload plus their own weight) and the drive wheels
  the rest, and under the pitching moment of traction the front and rear springs change by
  equal and opposite amounts, so the wheel load stays put until the unloaded caster lifts
  (at a total wheel torque of 2 × preload × caster_distance). The springs are stiff
  (2·10⁴ N/m: 3 mrad of pitch per 10 N·m) and damped near critically for the pitch mode.

Contacts (every choice, with its reason)
----------------------------------------
* **Friction by max.** MuJoCo combines the two geoms' friction by taking the max, so the
  floor carries friction 0 and ``condim = 1`` and each wheel carries the grip μ =
  ``wheel_friction`` (sliding; rolling and torsional 0) with ``condim = 3``: a point contact
  with normal force and two-dimensional tangential friction (longitudinal traction and the
  lateral force that *is* the nonholonomic constraint). ``condim = 4`` would add a torsional
  scrub the model does not have. Wheels and casters carry ``priority = 1`` so their own
  solref/solimp/condim apply to their contacts, not a mix with the floor's.
* **Elliptic cones** by default: with pyramidal cones and a large μ the pyramid's edges make
  the normal contact soft (the normal force is shared by the edge directions, whose
  regularisation grows with μ), and the robot sinks and rocks. ``cone = "pyramidal"`` is
  offered for comparison.
* **solref** ``(contact_timeconst, contact_dampratio)`` = (2 × timestep, 1): critically damped
  (no bounce) and as stiff as MuJoCo allows (it asks for a time constant of at least two
  steps). Soft contacts let a gripping wheel creep (a slip velocity and a rolling loss that
  grow with the time constant: with 5 ms instead, the open-loop speed drifts from the
  model's by 0.4 % in 2 s); tying the time constant to the step makes MuJoCo converge to
  the rolling model as the step shrinks. **solimp** (0.95, 0.99, 1 mm): stiff within a
  millimetre of penetration. ``noslip_iterations`` > 0 adds MuJoCo's no-slip pass (little
  change here once the contacts are this stiff).
* **Time step** ``plant.timestep`` (default 0.25 ms, four per control period), the
  ``implicitfast`` integrator (implicit in the damping of the caster springs), Newton solver.

Forces of (2.1) that are not contacts
-------------------------------------
The disturbance τ_d and the friction F(q̇) stand on the *left* of (2.1),
``M q̈ + V q̇ + F(q̇) + τ_d = B τ + Aᵀλ``, so the chassis receives the generalised force
``−(F + τ_d)`` in q = [x, y, Θ]: a horizontal force ``−(F_x + d₁, F_y + d₂)`` at the axle
midpoint and a yaw moment ``−(F_Θ + d₃)``, with F = [cosΘ f_v, sinΘ f_v, f_ω] from the
measured ν = [v, ω] exactly as :meth:`fosmc.robot.DifferentialDrive.friction_q`. MuJoCo's
``xfrc_applied`` acts at the body's centre of mass, so the moment is shifted by
(r_origin − r_com) × force. Both are re-evaluated at every MuJoCo step (τ_d at the step's
start time, F from the current velocity).

Lost traction ends a run. The motors are ideal torque sources (as in the model), so a wheel
whose torque exceeds μ N r_w spins up without bound, and MuJoCo's convex soft-contact model
pushes a fast-sliding contact apart: the robot hops on its spinning wheels and nothing after
that is physics. A run is therefore stopped, as failed, as soon as a wheel slips faster than
``plant.max_wheel_slip`` (0.5 m/s; a gripping wheel creeps at < 1 mm/s here), with the wheel,
the slip and the reason in its message.

Measurements are the chassis frame's: x, y of the axle midpoint, Θ the heading of the
chassis' forward axis (unwrapped), ẋ, ẏ the velocity of the axle midpoint and Θ̇ the
vertical angular velocity. What ``simulate`` does around the plant is the same for every
plant, written once in the Python-level driver (:mod:`fosmc.loop.driver`; this module is a
plant of its protocol, :class:`MujocoPlant`): sensor noise added to the measurement, the
nominal chart τ = (TᵀB)⁻¹u, the symmetric torque limit, torques held over the control period
(zero-order hold), and the stop rules (non-finite state, heading in the singular band,
tracking error beyond ``stop.max_error``; and here also a wheel slipping faster than
``plant.max_wheel_slip``, and MuJoCo reporting an unstable step) ending a run as a failed
result with its message (:mod:`fosmc.loop.stops`), never an exception (unless ``throw``).

References
----------
.. [1] E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based control",
   IROS 2012; MuJoCo documentation, "Computation" (soft contacts, friction cones) and
   "XML reference" (geom priority, condim, solref, solimp).
.. [2] Kumar & Chaudhary 2025, eq. (2.1)–(2.2).
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from fosmc.kernels import chassis as _kch
from fosmc.kernels.stops import Stop
from fosmc.robot import RobotParams

__all__ = ["GRAVITY", "MujocoPlant", "MujocoRobot", "build_mjcf", "estimate_seconds", "mass_properties",
           "MUJOCO_SERIES"]

#: Standard gravity, m/s².
GRAVITY = 9.81
#: Series recorded on MuJoCo beside the usual ones.
MUJOCO_SERIES = ("lateral_slip", "wheel_slip", "traction", "normal_force")

_CASTER_MASS = 0.05  # kg each
_CASTER_RADIUS = 0.02  # m
_CASTER_STIFFNESS = 2.0e4  # N/m
_SOLIMP = "0.95 0.99 0.001"


def scalar_params(params: RobotParams, b: int) -> dict[str, float]:
    """Run b's robot as the floats :class:`MujocoRobot` takes (name -> value, SI units)."""
    out = {}
    for name in ("mass", "inertia", "wheel_radius", "half_axle", "com_offset", "viscous_v", "viscous_omega",
                 "coulomb_v", "coulomb_omega"):
        value = np.asarray(getattr(params, name), dtype=float)
        out[name] = float(value if value.ndim == 0 else value[b])
    out["coulomb_smoothing"] = float(params.coulomb_smoothing)
    return out


def mass_properties(robot: dict, plant) -> dict[str, float]:
    """How m and I are shared out between chassis, wheels and casters (the MJCF's inertials).

    Parameters
    ----------
    robot : dict
        One run's true robot (``mass``, ``inertia``, ``wheel_radius``, ``half_axle``, ``com_offset``).
    plant : fosmc.config.PlantSettings

    Returns
    -------
    dict
        ``chassis_mass``, ``chassis_com`` (m ahead of the axle), ``chassis_izz`` (about its own
        centre of mass), ``wheel_mass``, ``wheel_spin``, ``wheel_izz``, ``caster_mass``,
        ``caster_preload`` (N per caster spring).

    Raises
    ------
    ValueError
        If the wheels and casters alone outweigh m or out-turn I, or the caster share is
        smaller than the casters' own weight; the message names the field.
    """
    m, inertia, rw, R, d = (robot[k] for k in ("mass", "inertia", "wheel_radius", "half_axle", "com_offset"))
    m_w, L = plant.wheel_mass, plant.caster_distance
    spin = plant.wheel_spin_inertia if plant.wheel_spin_inertia is not None else 0.5 * m_w * rw * rw
    wheel_izz = 0.25 * m_w * rw * rw  # a disc about a diameter
    m_c = m - 2.0 * m_w - 2.0 * _CASTER_MASS
    if m_c <= 0.1 * m:
        raise ValueError(f"`plant.wheel_mass` = {m_w!r} kg leaves too little of `robot.mass` = {m:g} kg for the chassis")
    d_c = m * d / m_c  # the whole robot's centre of mass sits d ahead of the axle
    caster_izz = 0.4 * _CASTER_MASS * _CASTER_RADIUS**2
    i_c = inertia - m_c * d_c**2 - 2.0 * (m_w * R * R + wheel_izz) - 2.0 * (_CASTER_MASS * L * L + caster_izz)
    if i_c <= 0.0:
        raise ValueError(f"`robot.inertia` = {inertia:g} kg·m² is smaller than the wheels and casters alone give "
                         f"(wheels at ±{R:g} m, casters at ±`plant.caster_distance` = {L:g} m)")
    preload = 0.5 * plant.caster_share * m * GRAVITY - _CASTER_MASS * GRAVITY
    if preload < 0.0:
        raise ValueError(f"`plant.caster_share` must be at least the casters' own weight share "
                         f"{2 * _CASTER_MASS / m:.3g}, got {plant.caster_share!r}")
    return {"chassis_mass": m_c, "chassis_com": d_c, "chassis_izz": i_c, "wheel_mass": m_w, "wheel_spin": spin,
            "wheel_izz": wheel_izz, "caster_mass": _CASTER_MASS, "caster_izz": caster_izz, "caster_preload": preload}


def build_mjcf(robot: dict, plant) -> str:
    """The MJCF text of one run's robot (see the module docstring for every choice).

    Parameters
    ----------
    robot : dict
        The true robot of one run: ``mass``, ``inertia``, ``wheel_radius``, ``half_axle``,
        ``com_offset`` (floats, SI units).
    plant : fosmc.config.PlantSettings
        Contact and solver options.

    Returns
    -------
    str
        An MJCF document; the chassis starts at the origin, heading along +x.
    """
    mp = mass_properties(robot, plant)
    rw, R, L = robot["wheel_radius"], robot["half_axle"], plant.caster_distance
    mu = plant.wheel_friction
    timeconst = plant.contact_timeconst if plant.contact_timeconst is not None else 2.0 * plant.timestep
    solref = f"{timeconst!r} {plant.contact_dampratio!r}"
    m_c, d_c, i_c = mp["chassis_mass"], mp["chassis_com"], mp["chassis_izz"]
    # Chassis roll and pitch inertia: not in the planar model; a plate's, I_xx = I_yy = I_zz / 2.
    k = _CASTER_STIFFNESS
    # Near-critical damping of the chassis pitch mode on the two springs: c = √(k_pitch J) / L².
    pitch_inertia = 0.5 * i_c
    damping = math.sqrt(2.0 * k * L * L * pitch_inertia) / (L * L)
    springref = -mp["caster_preload"] / k  # the spring pushes the caster down with the preload at q = 0
    caster_z = -(rw - _CASTER_RADIUS)

    def wheel(name: str, side: float) -> str:
        return (
            f'<body name="wheel_{name}" pos="0 {side * R!r} 0">'
            f'<joint name="wheel_{name}" type="hinge" axis="0 1 0" damping="0" armature="0"/>'
            f'<inertial pos="0 0 0" mass="{mp["wheel_mass"]!r}" '
            f'diaginertia="{mp["wheel_izz"]!r} {mp["wheel_spin"]!r} {mp["wheel_izz"]!r}"/>'
            f'<geom name="wheel_{name}" type="sphere" size="{rw!r}" condim="3" friction="{mu!r} 0 0" priority="1" '
            f'solref="{solref}" solimp="{_SOLIMP}"/>'
            f'</body>'
        )

    def caster(name: str, x: float) -> str:
        return (
            f'<body name="caster_{name}" pos="{x!r} 0 {caster_z!r}">'
            f'<joint name="caster_{name}" type="slide" axis="0 0 1" stiffness="{k!r}" springref="{springref!r}" '
            f'damping="{damping!r}"/>'
            f'<inertial pos="0 0 0" mass="{mp["caster_mass"]!r}" diaginertia="{mp["caster_izz"]!r} '
            f'{mp["caster_izz"]!r} {mp["caster_izz"]!r}"/>'
            f'<geom name="caster_{name}" type="sphere" size="{_CASTER_RADIUS!r}" condim="1" friction="0 0 0" '
            f'priority="1" solref="{solref}" solimp="{_SOLIMP}"/>'
            f'</body>'
        )

    return f"""<mujoco model="fosmc-differential-drive">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{plant.timestep!r}" gravity="0 0 {-GRAVITY!r}" integrator="{plant.integrator}" cone="{plant.cone}"
          solver="{plant.solver}" iterations="{plant.iterations}" tolerance="{plant.tolerance!r}"
          noslip_iterations="{plant.noslip_iterations}" impratio="{plant.impratio!r}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" condim="1" friction="0 0 0"/>
    <body name="chassis" pos="0 0 {rw!r}">
      <freejoint name="chassis"/>
      <inertial pos="{d_c!r} 0 0" mass="{m_c!r}" diaginertia="{0.5 * i_c!r} {0.5 * i_c!r} {i_c!r}"/>
      <geom name="chassis" type="box" size="{max(L, 0.05)!r} {0.8 * R!r} 0.01" contype="0" conaffinity="0"/>
      {wheel("right", -1.0)}
      {wheel("left", 1.0)}
      {caster("front", L)}
      {caster("rear", -L)}
    </body>
  </worldbody>
  <actuator>
    <motor name="right" joint="wheel_right" gear="1"/>
    <motor name="left" joint="wheel_left" gear="1"/>
  </actuator>
</mujoco>
"""


class MujocoRobot:
    """One run's robot on MuJoCo: build, place, drive and measure it.

    Parameters
    ----------
    robot : dict
        The true robot of the run (see :func:`build_mjcf`) plus its friction law
        (``viscous_v``, ``viscous_omega``, ``coulomb_v``, ``coulomb_omega``, ``coulomb_smoothing``).
    plant : fosmc.config.PlantSettings
    """

    def __init__(self, robot: dict, plant) -> None:
        import mujoco

        self._mj = mujoco
        self.robot, self.plant = dict(robot), plant
        self.xml = build_mjcf(robot, plant)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        name = lambda kind, n: mujoco.mj_name2id(self.model, kind, n)  # noqa: E731
        self.chassis = name(mujoco.mjtObj.mjOBJ_BODY, "chassis")
        self.wheel_bodies = (name(mujoco.mjtObj.mjOBJ_BODY, "wheel_right"), name(mujoco.mjtObj.mjOBJ_BODY, "wheel_left"))
        self.wheel_geoms = (name(mujoco.mjtObj.mjOBJ_GEOM, "wheel_right"), name(mujoco.mjtObj.mjOBJ_GEOM, "wheel_left"))
        self.floor = name(mujoco.mjtObj.mjOBJ_GEOM, "floor")
        jnt = lambda n: int(self.model.jnt_dofadr[name(mujoco.mjtObj.mjOBJ_JOINT, n)])  # noqa: E731
        self.wheel_dofs = (jnt("wheel_right"), jnt("wheel_left"))
        self._theta = 0.0
        self._vel = np.zeros(6)
        self._force = np.zeros(6)
        self.unstable = False
        self.caster_dofs = (jnt("caster_front"), jnt("caster_rear"))
        self._com_ahead = mass_properties(robot, plant)["chassis_com"]  # the chassis body's own centre of mass
        # Views of MuJoCo's own buffers, and the wrench constants, for the compiled per-step work
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._frc = self.data.xfrc_applied[self.chassis]
        consts = np.empty(_kch.N_WRENCH)
        consts[_kch.W_VISC_V], consts[_kch.W_VISC_W] = robot["viscous_v"], robot["viscous_omega"]
        consts[_kch.W_COUL_V], consts[_kch.W_COUL_W] = robot["coulomb_v"], robot["coulomb_omega"]
        consts[_kch.W_INV_EPS], consts[_kch.W_COM] = 1.0 / robot["coulomb_smoothing"], self._com_ahead
        self._consts = consts
        self._no_dist = np.zeros((1, 3))
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._calibrate()

    def _calibrate(self, rounds: int = 3) -> None:
        """Set the caster springs' preload screw so the casters carry exactly ``caster_share`` at rest.

        The spring's rest length is designed for a robot whose contacts do not penetrate; the
        soft contacts do, by a fraction of a millimetre that differs between wheels and
        casters, and the stiff spring turns that into newtons. Settling, measuring the caster
        load and correcting the rest length (``qpos_spring``) by the force error over the
        stiffness converges in two or three rounds.
        """
        mj, m = self._mj, self.model
        target = self.plant.caster_share * self.robot["mass"] * GRAVITY
        adr = [int(m.jnt_qposadr[m.dof_jntid[dof]]) for dof in self.caster_dofs]
        for _ in range(rounds):
            self.place(0.0, 0.0, 0.0, 0.0, 0.0)
            _, _, wheel_load = self.contacts(0.0)
            caster_load = self.robot["mass"] * GRAVITY - wheel_load.sum()
            correction = (target - caster_load) / 2.0 / _CASTER_STIFFNESS
            for a in adr:
                m.qpos_spring[a] -= correction
        self.weight_share = wheel_load / (self.robot["mass"] * GRAVITY)

    # ------------------------------------------------------------------ placement
    def place(self, x: float, y: float, theta: float, v: float, omega: float, settle: float = 0.1) -> None:
        """Put the robot at [x, y, Θ] moving with [v, ω], the wheels rolling, at rest vertically.

        The vertical degrees of freedom (heave, pitch, roll, caster springs) are first settled
        for ``settle`` seconds with the robot standing still, so a run starts from the
        equilibrium penetration instead of a drop.
        """
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        for _ in range(max(1, round(settle / m.opt.timestep))):
            mj.mj_step(m, d)
        d.qvel[:] = 0.0
        rw, R = self.robot["wheel_radius"], self.robot["half_axle"]
        # Keep the settled height and tilt; set the planar pose and velocity.
        qw, qx, qy, qz = d.qpos[3:7]
        tilt = np.array([qw, qx, qy, qz])
        yaw = np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])
        quat = np.empty(4)
        mj.mju_mulQuat(quat, yaw, tilt)
        d.qpos[0], d.qpos[1] = x, y
        d.qpos[3:7] = quat
        d.qvel[0], d.qvel[1] = v * math.cos(theta), v * math.sin(theta)
        d.qvel[5] = omega  # body-frame angular velocity; the chassis is (nearly) level
        d.qvel[self.wheel_dofs[0]] = (v + R * omega) / rw
        d.qvel[self.wheel_dofs[1]] = (v - R * omega) / rw
        d.time = 0.0
        mj.mj_forward(m, d)
        self._theta = float(theta)
        self.unstable = False

    # ------------------------------------------------------------------ measurements
    def measure(self) -> tuple[float, float, float, float, float, float]:
        """[x, y, Θ, ẋ, ẏ, Θ̇] of the chassis frame (axle midpoint), Θ unwrapped.

        Read from the free joint's qpos/qvel, which are current after ``mj_step`` (the body
        poses and velocities MuJoCo caches are those of the step's start): qvel[0:3] is the
        world velocity of the body frame origin, qvel[3:6] the angular velocity in the body frame.
        """
        m = _kch.measure(self._qpos, self._qvel, self._theta)
        self._theta = m[2]
        return m

    def contacts(self, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per wheel [right, left]: slip (rim speed − ground speed, m/s), traction used |f_t| / (μ N), N (newtons).

        Runs ``mj_forward`` first so the contact forces belong to the current state.
        """
        mj, m, d = self._mj, self.model, self.data
        mj.mj_forward(m, d)
        normal, tangential = np.zeros(2), np.zeros(2)
        geoms = d.contact.geom
        for w, geom in enumerate(self.wheel_geoms):
            for i in np.flatnonzero((geoms[:, 0] == geom) | (geoms[:, 1] == geom)):
                mj.mj_contactForce(m, d, int(i), self._force)
                normal[w] += self._force[0]
                tangential[w] += math.hypot(self._force[1], self._force[2])
        mu = self.plant.wheel_friction
        with np.errstate(divide="ignore", invalid="ignore"):
            traction = np.where(normal > 0, tangential / (mu * normal), np.where(tangential > 0, np.inf, 0.0))
        return self.wheel_slip(self.measure()), traction, normal

    def wheel_slip(self, measurement) -> np.ndarray:
        """[right, left] rim speed r_w φ̇ minus the ground speed of the wheel centre along the heading, m/s."""
        _, _, theta, xd, yd, thd = measurement
        v = math.cos(theta) * xd + math.sin(theta) * yd
        rw, R = self.robot["wheel_radius"], self.robot["half_axle"]
        qd = self.data.qvel
        return np.array([rw * qd[self.wheel_dofs[0]] - (v + R * thd), rw * qd[self.wheel_dofs[1]] - (v - R * thd)])

    # ------------------------------------------------------------------ driving
    def advance(self, tau: tuple[float, float], disturbance: np.ndarray | None, steps: int) -> None:
        """Hold the wheel torques for ``steps`` MuJoCo steps with τ_d and F(q̇) on the chassis.

        Parameters
        ----------
        tau : (τ_R, τ_L)
            Wheel torques in N·m.
        disturbance : (steps, 3) array or None
            τ_d = [d₁, d₂, d₃] at the start of each step, q-coordinates.
        steps : int
        """
        mj, m, d = self._mj, self.model, self.data
        d.ctrl[0], d.ctrl[1] = tau
        dist = self._no_dist if disturbance is None else disturbance
        has_d = disturbance is not None
        warning = d.warning[self._badqacc]
        bad = warning.number
        qpos, qvel, frc, consts, step = self._qpos, self._qvel, self._frc, self._consts, mj.mj_step
        theta = self._theta
        for k in range(steps):
            # F(q̇) + τ_d on the chassis from the state at the step's start (compiled), then the step
            theta = _kch.wrench(qpos, qvel, theta, k, consts, dist, has_d, frc)
            step(m, d)
        self._theta = theta
        if warning.number > bad or not _kch.finite(qpos, qvel):
            self.unstable = True

    def save(self) -> tuple:
        """The state to come back to (positions, velocities, time, warm start, unwrapped heading)."""
        d = self.data
        return d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.qacc_warmstart.copy(), float(d.time), self._theta

    def restore(self, saved: tuple) -> None:
        d = self.data
        d.qpos[:], d.qvel[:], d.act[:], d.qacc_warmstart[:], d.time, self._theta = saved
        self._mj.mj_forward(self.model, d)


def _check_timestep(problem) -> int:
    first = problem.scenarios[0]
    for i, s in enumerate(problem.scenarios):
        if s.plant != first.plant:
            raise ValueError(f"`plant` must be the same in every run of a batch on MuJoCo, got {first.plant!r} in run 0 "
                             f"and {s.plant!r} in run {i}")
    dt = first.plant.timestep
    n = round(problem.h / dt)
    if n < 1 or abs(n * dt - problem.h) > 1e-9 * problem.h:
        raise ValueError(f"`plant.timestep` must divide `time.step` into whole substeps, got {dt!r} s into "
                         f"{problem.h!r} s")
    return n


class MujocoPlant:
    """B runs of the robot on MuJoCo behind the plant protocol (:mod:`fosmc.loop.protocol`).

    ``simulate`` drives it through the Python-level driver (:mod:`fosmc.loop.driver`) when
    ``plant.kind = "mujoco"``; beside the usual series it records four of its own:
    ``lateral_slip`` (n_t, B), −ẋ sinΘ + ẏ cosΘ in m/s (0 when (2.2) holds); ``wheel_slip``
    (n_t, B, 2), rim speed r_w φ̇ minus the ground speed of the wheel centre along the heading,
    m/s; ``traction`` (n_t, B, 2), the share of friction used, |f_t| / (μ N) (1 = sliding);
    ``normal_force`` (n_t, B, 2), N, in newtons (each wheel pair is [right, left]); and χ̇ is
    the measured one (it need not be v sinΘ when a wheel slips).

    Parameters
    ----------
    problem : fosmc.problem.Problem
        The true robots (one MJCF each), the plant settings (the same for every run), x0, h
        and τ_d.
    reuse : MujocoPlant, optional
        A plant whose MuJoCo models may serve this one (a model is taken over for a run whose
        true robot and plant settings are its run's); it must not be stepped any more.

    Attributes
    ----------
    keys : list of tuple
        Per run, what its model is built from (the robot's floats and the plant settings).
    """

    name = "mujoco"
    records = {"chi_dot": (2,), "lateral_slip": (), "wheel_slip": (2,), "traction": (2,), "normal_force": (2,)}
    tau_d_substeps = None  # τ_d at its own step times (below)

    def __init__(self, problem, *, reuse: "MujocoPlant | None" = None) -> None:
        self.problem = problem
        self.steps = _check_timestep(problem)  # MuJoCo steps per control period
        self.settings = problem.scenarios[0].plant
        true = problem.plant.params
        robots = [scalar_params(true, b) for b in range(problem.batch_size)]
        settings = self.settings.model_dump_json()
        self.keys = [(tuple(sorted(r.items())), settings) for r in robots]
        # Building (and calibrating) a model is the costly part: take ``reuse``'s where a run's
        # true robot and the plant settings are the same (each model serves one run).
        spare: dict = {}
        for key, robot in zip(reuse.keys, reuse.robots) if reuse is not None else ():
            spare.setdefault(key, []).append(robot)
        self.robots = [spare[key].pop() if spare.get(key) else MujocoRobot(r, self.settings)
                       for key, r in zip(self.keys, robots)]
        self._table, self._table_start = None, 0
        self.reset()

    def reset(self) -> None:
        for robot, x0 in zip(self.robots, self.problem.x0):
            robot.place(*map(float, x0))
        self._saved = [r.save() for r in self.robots]
        self._meas = self._state = None
        self._table, self._table_start = None, 0

    def _measured(self) -> np.ndarray:
        """[x, y, Θ, ẋ, ẏ, Θ̇] of every chassis now (cached until the robots move)."""
        if self._meas is None:
            self._meas = np.array([r.measure() for r in self.robots])
            self._state = None
        return self._meas

    def state(self) -> np.ndarray:
        m = self._measured()
        if self._state is None:
            x = self._state = np.empty((m.shape[0], 5))
            x[:, :3] = m[:, :3]
            x[:, 3] = np.cos(m[:, 2]) * m[:, 3] + np.sin(m[:, 2]) * m[:, 4]  # v, along the heading
            x[:, 4] = m[:, 5]
        return self._state

    def measure(self, noise):
        m = self._measured()
        return m[:, 1:3] + noise[:, :2], m[:, 4:6] + noise[:, 2:]  # noise (B or 1, 4) broadcasts

    def measure_pose(self, noise):
        """The chassis pose [x, y, Θ] and ν = [v, ω] (v along the heading), with the noise (B or 1, 5) added."""
        x = self.state()
        return x[:, :3] + noise[:, :3], x[:, 3:] + noise[:, 3:]

    def check(self, codes, details) -> None:
        """An unstable step (or a non-finite state) first, then a wheel slipping beyond ``plant.max_wheel_slip``."""
        m = self._measured()
        limit = self.settings.max_wheel_slip
        for b, robot in enumerate(self.robots):
            if codes[b]:
                continue
            if robot.unstable or not _kch.finite(m[b], m[b]):
                codes[b] = Stop.PLANT_UNSTABLE
                continue
            slip = robot.wheel_slip(m[b])
            if abs(slip[0]) > limit or abs(slip[1]) > limit:
                w = int(np.argmax(np.abs(slip)))
                codes[b], details[b] = Stop.WHEEL_SLIP, (w, float(slip[w]), limit)

    def advance(self, n, i, tau, dist, running):
        """The runs still running over [t_n, t_n + h): the torques held for ``steps`` MuJoCo steps,
        τ_d at each step's start time (tabulated 250 periods at a time)."""
        p, steps = self.problem, self.steps
        table = None
        if p.disturbance is not None:
            if self._table is None or n >= self._table_start + 250:
                self._table_start = n
                end = min(n + 250, p.n_steps)
                self._table = p.disturbance.sample_grid(np.arange(n * steps, end * steps) * self.settings.timestep)
            table = self._table
        for b, robot in enumerate(self.robots):
            if not running[b]:
                continue
            self._saved[b] = robot.save()
            d = None
            if table is not None:
                i0 = (n - self._table_start) * steps
                d = table[i0:i0 + steps, b if table.shape[1] > 1 else 0]
            robot.advance((float(tau[b, 0]), float(tau[b, 1])), d, steps)
        self._meas = None
        return {}

    def hold(self, runs) -> None:
        for b in runs:
            self.robots[b].restore(self._saved[b])
        self._meas = None

    def record(self, k, buffers) -> None:
        m = self._measured()
        if "chi_dot" in buffers:
            buffers["chi_dot"][k] = m[:, 4:6]
        if "lateral_slip" in buffers:
            buffers["lateral_slip"][k] = -np.sin(m[:, 2]) * m[:, 3] + np.cos(m[:, 2]) * m[:, 4]
        # The contact series cost an mj_forward per run and period (a third of the loop): only when asked.
        if {"wheel_slip", "traction", "normal_force"} & set(buffers):
            for b, robot in enumerate(self.robots):
                slip, traction, normal = robot.contacts(m[b, 2])
                for name, value in (("wheel_slip", slip), ("traction", traction), ("normal_force", normal)):
                    if name in buffers:
                        buffers[name][k, b] = value

    def describe(self) -> dict:
        return {"name": "mujoco", "timestep": self.settings.timestep, "substeps": self.steps,
                "mujoco": _mujoco_version(), "options": self.settings.model_dump(mode="json")}


def _mujoco_version() -> str:
    import mujoco

    return mujoco.__version__


def estimate_seconds(problem, calibration_steps: int = 400) -> tuple[float, int]:
    """A lower bound of the wall time of ``simulate`` on ``problem`` with the robot on MuJoCo, from a short timing run.

    The cost of one MuJoCo step (the compiled τ_d and friction wrench, then ``mj_step``)
    hardly depends on the time step; the number of steps does: each run settles three times
    for 0.1 s (:meth:`MujocoRobot._calibrate`) and once more when placed, then steps
    ``time.final / plant.timestep`` times. So a robot of the problem's first run is built at
    the default time step, ``calibration_steps`` steps are timed, and the time per step is
    multiplied by every run's steps.

    Returns
    -------
    seconds : float
        Estimated wall time, s (the controller's own time per period comes on top).
    steps : int
        MuJoCo steps of all runs.
    """
    plant = problem.scenarios[0].plant
    default = type(plant)()
    quick = plant.model_copy(update={"timestep": default.timestep, "contact_timeconst": None})
    robot = MujocoRobot(scalar_params(problem.plant.params, 0), quick)
    robot.place(*map(float, problem.x0[0]), settle=default.timestep)
    start = _time.perf_counter()
    robot.advance((0.0, 0.0), None, calibration_steps)
    per_step = (_time.perf_counter() - start) / calibration_steps
    settle = 4 * max(1, round(0.1 / plant.timestep))
    steps = problem.batch_size * (settle + problem.n_steps * _check_timestep(problem))
    return per_step * steps, steps
