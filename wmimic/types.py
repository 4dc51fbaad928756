"""Model and Data: the device-side counterparts of MuJoCo's mjModel and mjData.

Field names are MuJoCo's. Every Data field carries a leading ``nworld`` axis. Quaternions in ``qpos`` and ``xquat``
are ``w, x, y, z``; quaternion constants of the Model (``body_quat``, ...) are ``wp.quat`` (``x, y, z, w``),
converted once by :func:`wmimic.put_model`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from wmimic.kernels.math import vec10


@dataclasses.dataclass
class Model:
    """Constants of one MJCF model, on one Warp device. Built by :func:`wmimic.put_model`."""

    device: str
    """Warp device the arrays live on ("cpu", "cuda:0")."""
    side_stream: wp.Stream | None
    """A second stream on a CUDA device, for stages that can run beside others (:func:`wmimic.forward`); None on
    the CPU."""
    nq: int
    """Number of generalized coordinates."""
    nv: int
    """Number of degrees of freedom."""
    nbody: int
    """Number of bodies, the world body 0 included."""
    njnt: int
    """Number of joints."""
    ngeom: int
    """Number of geoms."""
    nu: int
    """Number of actuators."""
    nact: int
    """Size of a PD action: 3 per ball joint (a rotation vector), 1 per hinge or slide joint."""
    model_name: str
    """The MJCF's model name (``<mujoco model="...">``); clips record it as their ``character``."""
    body_names: list[str]
    """Body names, by body id."""
    jnt_names: list[str]
    """Joint names, by joint id."""
    geom_names: list[str]
    """Geom names, by geom id."""
    opt_timestep: float
    """Physics time step [s]."""
    opt_gravity: wp.vec3
    """Gravitational acceleration [m/s^2]."""
    qpos0: wp.array
    """Reference configuration (nq,)."""
    qpos_spring: wp.array
    """Spring reference configuration (nq,)."""
    body_parentid: wp.array
    """Parent body id (nbody,)."""
    body_levels: tuple[tuple[int, int], ...]
    """(start in ``body_level``, count) of each tree level, world (level 0) first: the launches of the
    parent-to-child recursions."""
    body_level: wp.array
    """Body ids grouped by tree depth, level after level (nbody,)."""
    body_rootid: wp.array
    """Id of the root body of each body's kinematic tree (nbody,)."""
    body_treeend: wp.array
    """One past the last body id of each body's subtree (nbody,); subtrees are contiguous in depth-first order."""
    body_jntadr: wp.array
    """First joint id of each body, -1 if none (nbody,)."""
    body_jntnum: wp.array
    """Number of joints of each body (nbody,)."""
    body_dofadr: wp.array
    """First dof of each body, -1 if none (nbody,)."""
    body_dofnum: wp.array
    """Number of dofs of each body (nbody,)."""
    body_pos: wp.array
    """Body frame position in the parent frame [m] (nbody,) vec3."""
    body_quat: wp.array
    """Body frame orientation in the parent frame (nbody,) wp.quat."""
    body_ipos: wp.array
    """Inertial frame position in the body frame [m] (nbody,) vec3."""
    body_iquat: wp.array
    """Inertial frame orientation in the body frame (nbody,) wp.quat."""
    body_mass: wp.array
    """Body mass [kg] (nbody,)."""
    body_subtreemass: wp.array
    """Mass of each body's subtree [kg] (nbody,)."""
    body_inertia: wp.array
    """Principal inertia in the inertial frame [kg m^2] (nbody,) vec3."""
    jnt_type: wp.array
    """Joint type as mjtJoint: 0 free, 1 ball, 2 slide, 3 hinge (njnt,)."""
    jnt_qposadr: wp.array
    """First qpos address of each joint (njnt,)."""
    jnt_dofadr: wp.array
    """First dof address of each joint (njnt,)."""
    jnt_bodyid: wp.array
    """Body of each joint (njnt,)."""
    jnt_pos: wp.array
    """Joint anchor in the body frame [m] (njnt,) vec3."""
    jnt_axis: wp.array
    """Joint axis in the body frame (njnt,) vec3."""
    dof_bodyid: wp.array
    """Body of each dof (nv,)."""
    geom_type: wp.array
    """Geom type as mjtGeom (ngeom,)."""
    geom_bodyid: wp.array
    """Body of each geom (ngeom,)."""
    geom_pos: wp.array
    """Geom position in the body frame [m] (ngeom,) vec3."""
    geom_quat: wp.array
    """Geom orientation in the body frame (ngeom,) wp.quat."""
    geom_size: wp.array
    """Geom size parameters as MuJoCo's [m] (ngeom,) vec3."""
    jnt_stiffness: wp.array
    """Joint spring stiffness (njnt,)."""
    dof_armature: wp.array
    """Armature inertia added to the mass-matrix diagonal (nv,)."""
    dof_damping: wp.array
    """Joint damping (nv,)."""
    body_subtree_num: wp.array
    """Bodies in each body's subtree, itself included (nbody,); 0 for the world body."""
    body_subtree_adr: wp.array
    """First entry of each body's subtree in ``body_subtree`` (nbody,)."""
    body_subtree: wp.array
    """The bodies of each subtree in ascending order, one subtree after another (sum of body_subtree_num,)."""
    m_pair_i: wp.array
    """(dof, ancestor dof) pairs of the mass matrix's nonzeros: the dof (nmpair,); ancestors include the dof."""
    m_pair_j: wp.array
    """The ancestor dof of each mass-matrix pair (nmpair,)."""
    h_pair_i: wp.array
    h_pair_j: wp.array
    """The Newton Hessian's lower-triangle pairs (i >= j) (nhpair,): the mass matrix's and those coupled by contacts
    between two moving bodies."""
    actuator_trnid: wp.array
    """Joint driven by each actuator (nu,)."""
    actuator_gear: wp.array
    """Gear of each actuator: the joint's gear (hinge, slide) or local axis (ball) (nu,) vec3."""
    actuator_gain: wp.array
    """Fixed gain gainprm[0] (nu,)."""
    actuator_bias: wp.array
    """Affine bias biasprm[0:3]: constant, length and velocity coefficients (nu,) vec3."""
    actuator_ctrlrange: wp.array
    """Control range (nu,) vec2."""
    actuator_forcerange: wp.array
    """Force range [N or N m] (nu,) vec2."""
    actuator_ctrllimited: wp.array
    """1 if the control is clamped to ctrlrange (nu,)."""
    actuator_forcelimited: wp.array
    """1 if the force is clamped to forcerange (nu,)."""
    actfrclimited: bool
    """Whether any hinge or slide joint clamps its total actuator force (``actuatorfrcrange``)."""
    dof_actfrclimited: wp.array
    """1 where the dof's hinge or slide joint clamps its total actuator force, else 0 (nv,)."""
    dof_actfrcrange: wp.array
    """That joint's actuator force range [N or N m] (nv,) vec2."""
    jnt_actadr: wp.array
    """Address of each joint's PD targets in the action vector, -1 for free joints (njnt,)."""
    dof_motor: wp.array
    """The actuator that PD control drives for each dof, or -1 (nv,): a motor (unit gear along the dof, gain 1, no
    bias) or a servo (a position actuator with unit gear; see wmimic.control.actuator_layout)."""
    dof_servo: wp.array
    """1 where ``dof_motor`` is a servo, whose ``ctrl`` is the target itself, 0 for a motor (nv,)."""
    pd_missing: str
    """Why PD control cannot drive this model ("" when it can): the first targeted dof without an actuator."""
    nlimit: int
    """Joint-limit slots (two per limited hinge or slide, one per limited ball joint): efc rows 0..nlimit-1."""
    nconmax: int
    """Contact slots per world: every contact the model's geom pairs can produce (see
    kernels/constraint.py), so contacts cannot overflow."""
    njmax: int
    """Constraint rows per world (joint-limit rows, tendon-limit rows, equality rows, then 4 rows per pyramidal
    contact slot, 1 per frictionless, then the friction-loss rows)."""
    npair: int
    """Geom pairs that can collide."""
    opt_iterations: int
    """Newton solver iterations at most (opt.iterations)."""
    opt_tolerance: float
    """Newton solver tolerance on the scaled improvement and gradient (opt.tolerance)."""
    opt_ls_iterations: int
    """Line-search points per Newton iteration at most (opt.ls_iterations)."""
    opt_ls_tolerance: float
    """Line-search tolerance, a factor on tolerance (opt.ls_tolerance)."""
    disable_warmstart: bool
    """mjDSBL_WARMSTART is set."""
    solver_cg: bool
    """opt.solver is CG: MuJoCo's conjugate gradient (M-preconditioned, Polak-Ribiere), else Newton's method (also
    for PGS, which agrees with MuJoCo's only where its solve converges)."""
    disable_island: bool
    """mjDSBL_ISLAND is set: the solver takes a world's constraints as one problem, else island by island."""
    ntree: int
    """Kinematic trees (mjModel's ntree): the bodies under one child of the world."""
    dof_treeid: wp.array
    """Tree of each dof (nv,)."""
    jnt_range: wp.array
    """Joint ranges (njnt,) vec2."""
    jnt_margin: wp.array
    """Joint-limit margins (njnt,)."""
    body_dofmask: wp.array
    """1 where dof j moves body i (an ancestor's or its own dof) (nbody, nv)."""
    lim_jnt: wp.array
    """Joint of each limit slot (nlimit,)."""
    lim_side: wp.array
    """Side of each limit slot: -1 lower, +1 upper, 0 a ball joint's cone (nlimit,)."""
    ntendonlimit: int
    """Tendon-limit slots, two per limited (fixed) tendon: efc rows nlimit..nlimit+ntendonlimit-1."""
    tlim_tendon: wp.array
    """Tendon of each tendon-limit slot (ntendonlimit,)."""
    tlim_side: wp.array
    """Side of each tendon-limit slot: -1 lower, +1 upper (ntendonlimit,)."""
    tendon_adr: wp.array
    """First wrap of each tendon (ntendon,)."""
    tendon_num: wp.array
    """Wraps of each tendon (ntendon,); a fixed tendon's wraps are its joints."""
    tendon_range: wp.array
    """Tendon length ranges (ntendon,) vec2."""
    tendon_margin: wp.array
    """Tendon-limit margins (ntendon,)."""
    wrap_type: wp.array
    """mjtWrap of each wrap (nwrap,): a fixed tendon's joints, a spatial tendon's sites and pulleys."""
    wrap_qposadr: wp.array
    """qpos address of a joint wrap's joint, else -1 (nwrap,)."""
    wrap_dofadr: wp.array
    """dof of a joint wrap's joint, else -1 (nwrap,)."""
    wrap_body: wp.array
    """Body of a site wrap's site, else -1 (nwrap,)."""
    wrap_local: wp.array
    """Position of a site wrap's site in its body's frame (nwrap,) vec3."""
    wrap_coef: wp.array
    """wrap_prm: a joint's coefficient in its fixed tendon's length, a pulley's divisor (nwrap,)."""
    neq: int
    """Active equality constraints (connect, weld, joint), in model order."""
    eq_type: wp.array
    """mjtEq of each (neq,)."""
    eq_obj1id: wp.array
    """Body (connect, weld) or joint (joint) 1 of each (neq,)."""
    eq_obj2id: wp.array
    """Body or joint 2 of each, -1 for a joint equality on one joint (neq,)."""
    eq_efcadr: wp.array
    """First efc row of each (neq,)."""
    eq_data: wp.array
    """eq_data of each (neq, mjNEQDATA): anchors, a weld's relpose and torquescale, a joint's polynomial."""
    eq_qposadr1: wp.array
    """A joint equality's joint 1 qpos address, else -1 (neq,)."""
    eq_dofadr1: wp.array
    """A joint equality's joint 1 dof, else -1 (neq,)."""
    eq_qposadr2: wp.array
    """A joint equality's joint 2 qpos address, -1 if none (neq,)."""
    eq_dofadr2: wp.array
    """A joint equality's joint 2 dof, -1 if none (neq,)."""
    eq_ref: wp.array
    """A joint equality's joints' qpos0 (neq,) vec2."""
    eq_relpose: wp.array
    """A weld's relpose as a Warp quaternion (neq,)."""
    efc_impadr: wp.array
    """First row of the constraint whose violation norm sets each row's impedance (njmax,)."""
    efc_impnum: wp.array
    """Rows of that constraint: 3 for a connect, 6 for a weld, else 1 (njmax,)."""
    ntendon: int
    """Tendons (fixed and spatial), all of them: their length and Jacobian are computed each step (mj_tendon)."""
    ten_dofadr: wp.array
    """First entry in ``ten_dof`` of each tendon (ntendon,)."""
    ten_dofnum: wp.array
    """Dofs each tendon's Jacobian can touch (ntendon,)."""
    ten_dof: wp.array
    """The dofs of each tendon, tendon after tendon, ascending."""
    tendon_stiffness: wp.array
    """Tendon stiffness (ntendon,)."""
    tendon_lengthspring: wp.array
    """Tendon spring's dead band [lo, hi] (ntendon,) vec2: the spring pulls toward it from outside."""
    tendon_damping: wp.array
    """Tendon damping (ntendon,)."""
    fric_tendon: wp.array
    """Tendon of each friction-loss row, -1 for a dof's (nfriction,)."""
    nfriction: int
    """Friction-loss rows: one per dof with frictionloss > 0, the last efc rows (njmax - nfriction ..)."""
    fric_dof: wp.array
    """Dof of each friction-loss row, -1 for a tendon's (nfriction,): the dofs' rows first, then the tendons'."""
    efc_type: wp.array
    """Kind of each efc row, an :class:`wmimic.constraint.EfcType` (njmax,)."""
    efc_frictionloss: wp.array
    """frictionloss of each efc row, 0 but on friction-loss rows (njmax,)."""
    pair_geom1: wp.array
    """First geom of each collision pair, the one of the lower type (a plane, sphere or capsule) (npair,)."""
    pair_geom2: wp.array
    """Second geom of each collision pair (npair,)."""
    pair_slot: wp.array
    """First contact slot of each pair (npair,)."""
    pair_nslot: wp.array
    """Contact slots of each pair (``kernels/collision.PAIR_SLOTS``) (npair,)."""
    pair_margin: wp.array
    """Detection distance of each pair: margin + gap (the two geoms' summed, or the explicit pair's), as MuJoCo 4.0
    detects contacts (npair,)."""
    pair_cand: wp.array
    """-1 for a pair of fixed geoms, else the broadphase candidate slot whose terrain box is the pair's world-body
    geom (``Data.cand_geom``; wmimic.collision_driver.broadphase_layout) (npair,)."""
    ncand: int
    """Broadphase candidate slots per world (0 without a terrain broadphase)."""
    nbp_geom: int
    """Geoms with broadphase candidate slots."""
    bp_geom: wp.array
    """The geoms with broadphase candidate slots (nbp_geom,) (wmimic.collision_driver.Broadphase)."""
    bp_radius: wp.array
    """Their query radius [m]: bounding sphere plus margin and gap (nbp_geom,)."""
    bp_candadr: wp.array
    """First candidate slot of each (nbp_geom,)."""
    bp_candnum: wp.array
    """Candidate slots of each: the most terrain boxes a query of its radius can list (nbp_geom,)."""
    bp_origin: wp.vec2
    """Corner (x, y) [m] of the broadphase grid."""
    bp_shape: wp.vec2i
    """Cells of the grid along x and y."""
    bp_cell: float
    """Side of a grid cell [m]."""
    bp_celladr: wp.array
    """CSR offsets of each cell's boxes, cells row-major over (y, x) (ncell + 1,)."""
    bp_cellbox: wp.array
    """Box indices of each cell's list (into ``bp_boxgeom``)."""
    bp_boxgeom: wp.array
    """The terrain's box geoms (nbox,)."""
    bp_boxrange: wp.array
    """Cells each box covers: x0, x1, y0, y1, inclusive (nbox,) vec4i."""
    bp_boxlo: wp.array
    """World bounding box of each box, low corner (nbox,) vec3."""
    bp_boxhi: wp.array
    """High corner (nbox,) vec3."""
    con_geom1: wp.array
    """First geom of each contact slot (nconmax,)."""
    con_geom2: wp.array
    """Other geom of each contact slot (nconmax,)."""
    con_efcadr: wp.array
    """First efc row of each contact slot (nconmax,)."""
    con_dim: wp.array
    """condim of each contact slot, 1 or 3 (nconmax,)."""
    con_friction: wp.array
    """Tangential friction coefficients of each contact slot (nconmax,) vec2."""
    con_includemargin: wp.array
    """margin of each contact slot (nconmax,): contacts farther than this are detected but make no constraint rows
    (MuJoCo's excluded contacts)."""
    efc_dofadr: wp.array
    """First entry in ``efc_dof`` of each efc row (njmax,)."""
    efc_dofnum: wp.array
    """Number of dofs each efc row's Jacobian can touch (njmax,): 1 or 3 for a joint limit, the dofs of the
    contact bodies' ancestors for a contact row."""
    efc_dof: wp.array
    """The dofs of each efc row, row after row, ascending (sum of efc_dofnum,); the row's Jacobian is zero on
    every other dof."""
    efc_treeadr: wp.array
    """First entry in ``efc_tree`` of each efc row (njmax,)."""
    efc_treenum: wp.array
    """Number of trees each efc row's dofs belong to (njmax,): 1, or 2 for a contact or equality between two
    trees, or a tendon's trees."""
    efc_tree: wp.array
    """The trees of each efc row, row after row, ascending (sum of efc_treenum,): a row joins them into one
    island."""
    efc_solimp: wp.array
    """solimp of each efc row, clamped as MuJoCo does (njmax,) 5-vector."""
    efc_k: wp.array
    """Reference stiffness K of each row, from solref and solimp (njmax,)."""
    efc_b: wp.array
    """Reference damping B of each row (njmax,)."""
    efc_diagapprox: wp.array
    """MuJoCo's diagApprox of each row from body_invweight0 / dof_invweight0 (a pyramid's first edge for all
    its edges) (njmax,)."""
    efc_rscale: wp.array
    """R multiplier: 2 mu^2 for pyramidal edges (mu = friction / sqrt(impratio)), else 1 (njmax,)."""
    disable_gravity: bool
    """mjDSBL_GRAVITY is set."""
    disable_spring: bool
    """mjDSBL_SPRING is set."""
    disable_damper: bool
    """mjDSBL_DAMPER is set."""
    disable_clampctrl: bool
    """mjDSBL_CLAMPCTRL is set."""
    disable_actuation: bool
    """mjDSBL_ACTUATION is set."""
    implicit_damping: bool
    """Euler treats joint damping implicitly (some dof has damping and mjDSBL_EULERDAMP is not set)."""
    implicitfast: bool
    """The implicitfast integrator: the velocity update solves with qM + h (damping + the actuators' velocity
    gains), as mj_implicit does without the Coriolis derivative (:func:`wmimic.forward.euler`)."""
    body_diffweight: wp.array
    """Imitation weight of each body's joint (DeepMimic's DiffWeight) (nbody,); see :mod:`wmimic.character`."""
    body_endeff: wp.array
    """1 for an end effector, else 0 (nbody,)."""
    body_kp: wp.array
    """PD stiffness of the body's joint [N m/rad] (nbody,)."""
    body_fallcontact: wp.array
    """1 if ground contact of this body ends an episode (DeepMimic's EnableFallContact), else 0 (nbody,)."""
    ground_height: float
    """Height of the ground plane [m] used for heights above ground (0 for a plane through the origin)."""

    host: dict[str, np.ndarray] = dataclasses.field(default_factory=dict, repr=False)
    """Host (numpy) copies of the fields of ``wmimic.io.HOST_FIELDS`` and, in float64, ``qpos0``, ``body_mass`` and
    ``body_diffweight``, for orchestration code that must not read the device."""


@dataclasses.dataclass
class Data:
    """Per-world state and derived quantities, named as mjData's, each with a leading ``nworld`` axis.

    Built by :func:`wmimic.make_data`. Positions are in metres, velocities in m/s and rad/s, in the world frame
    unless stated. Spatial 6-vectors are (angular, linear) at the tree's centre of mass ``subtree_com[root]``.
    """

    nworld: int
    """Number of worlds."""
    time: wp.array
    """Simulation time [s] (nworld,)."""
    qpos: wp.array
    """Generalized coordinates (nworld, nq); quaternions w, x, y, z."""
    qvel: wp.array
    """Generalized velocities (nworld, nv); ball and free angular parts in the body frame, as MuJoCo."""
    xpos: wp.array
    """Body frame positions [m] (nworld, nbody) vec3."""
    xquat: wp.array
    """Body frame orientations, w, x, y, z (nworld, nbody) vec4."""
    xmat: wp.array
    """Body frame orientations as rotation matrices (nworld, nbody) mat33."""
    xipos: wp.array
    """Body centre-of-mass positions [m] (nworld, nbody) vec3."""
    ximat: wp.array
    """Body inertial-frame orientations (nworld, nbody) mat33."""
    xanchor: wp.array
    """Joint anchors [m] (nworld, njnt) vec3."""
    xaxis: wp.array
    """Joint axes (nworld, njnt) vec3."""
    geom_xpos: wp.array
    """Geom positions [m] (nworld, ngeom) vec3."""
    geom_xmat: wp.array
    """Geom orientations (nworld, ngeom) mat33."""
    subtree_com: wp.array
    """Centre of mass of each body's subtree [m] (nworld, nbody) vec3."""
    cinert: wp.array
    """Body inertias in the com-based frame (nworld, nbody) 10-vector (see kernels/math.py)."""
    cdof: wp.array
    """Dof motion subspaces in the com-based frame (nworld, nv) spatial_vector."""
    cvel: wp.array
    """Body spatial velocities in the com-based frame (nworld, nbody) spatial_vector."""
    cdof_dot: wp.array
    """Time derivative of cdof (nworld, nv) spatial_vector."""
    ctrl: wp.array
    """Actuator controls (nworld, nu)."""
    qfrc_applied: wp.array
    """Applied generalized forces (nworld, nv)."""
    xfrc_applied: wp.array
    """Applied body force and torque at the body's centre of mass, world frame, as mjData's 6 numbers
    (force, torque) (nworld, nbody) spatial_vector [N, N m]."""
    crb: wp.array
    """Composite rigid-body inertias (nworld, nbody) 10-vector."""
    qM: wp.array
    """Joint-space mass matrix, dense (nworld, nv, nv) [kg, kg m, kg m^2]."""
    qLD: wp.array
    """Cholesky factor L (lower) of qM (nworld, nv, nv)."""
    cacc: wp.array
    """Body spatial accelerations of rne's bias pass (nworld, nbody) spatial_vector."""
    cfrc_int: wp.array
    """Subtree sums of rne's body forces (nworld, nbody) spatial_vector."""
    cfrc_body: wp.array
    """rne's force of each body alone (nworld, nbody) spatial_vector (scratch)."""
    cfrc_ext: wp.array
    """xfrc_applied as spatial forces at the tree's com (nworld, nbody) spatial_vector (scratch)."""
    cfrc_xfrc: wp.array
    """Subtree sums of cfrc_ext (nworld, nbody) spatial_vector (scratch)."""
    qfrc_bias: wp.array
    """Bias forces: Coriolis, centrifugal and gravitational (nworld, nv)."""
    qfrc_passive: wp.array
    """Spring and damper forces (nworld, nv)."""
    actuator_force: wp.array
    """Actuator forces (nworld, nu)."""
    qfrc_actuator: wp.array
    """Actuator generalized forces (nworld, nv)."""
    qfrc_xfrc: wp.array
    """Generalized force of xfrc_applied (nworld, nv)."""
    qfrc_smooth: wp.array
    """passive - bias + applied + actuator + J^T xfrc_applied (nworld, nv)."""
    qacc: wp.array
    """Generalized accelerations (nworld, nv)."""
    qH: wp.array
    """Cholesky factor L of qM + dt diag(dof_damping), Euler's implicit damping (nworld, nv, nv)."""
    qacc_euler: wp.array
    """The acceleration Euler integrates with: qacc, or (qM + dt D)^-1 (qfrc_smooth + qfrc_constraint) with
    implicit damping (nworld, nv)."""
    qacc_smooth: wp.array
    """Unconstrained acceleration qM^-1 qfrc_smooth (nworld, nv)."""
    qacc_warmstart: wp.array
    """The previous step's qacc, the solver's warm start (nworld, nv)."""
    qfrc_constraint: wp.array
    """Constraint forces J' efc_force (nworld, nv)."""
    qfrc_total: wp.array
    """qfrc_smooth + qfrc_constraint (nworld, nv)."""
    ncon: wp.array
    """Number of contacts (nworld,)."""
    contact_dist: wp.array
    """Signed distance of each contact slot [m], as mjContact.dist (nworld, nconmax)."""
    contact_pos: wp.array
    """Contact positions, midway between the surfaces [m] (nworld, nconmax) vec3."""
    contact_frame: wp.array
    """Contact frames, rows normal (from geom1 to geom2) and two tangents (nworld, nconmax) mat33."""
    contact_active: wp.array
    """1 where a contact slot holds a contact this step (nworld, nconmax)."""
    contact_geom: wp.array
    """The two geoms of each contact slot this step, as MuJoCo's contact.geom (a broadphase candidate's terrain box
    changes from step to step) (nworld, nconmax) vec2i."""
    cand_geom: wp.array
    """The terrain box of each broadphase candidate slot this step, -1 for none (nworld, max(ncand, 1))."""
    body_contact: wp.array
    """1 where a body touches a geom of the world body, e.g. the floor (nworld, nbody)."""
    nefc: wp.array
    """Number of instantiated constraint rows (nworld,)."""
    efc_J: wp.array
    """Constraint Jacobian, rows in the fixed layout of kernels/constraint.py (nworld, njmax, nv); the rows not
    instantiated this step (``efc_D`` 0) hold stale values, as MuJoCo's past nefc."""
    efc_pos: wp.array
    """Constraint distances (nworld, njmax)."""
    efc_margin: wp.array
    """Constraint margins (nworld, njmax)."""
    efc_active: wp.array
    """1 where a row is instantiated this step (nworld, njmax)."""
    efc_R: wp.array
    """Regularizer R (nworld, njmax); 0 on rows not instantiated."""
    efc_D: wp.array
    """1 / R (nworld, njmax); 0 on rows not instantiated."""
    efc_aref: wp.array
    """Reference acceleration (nworld, njmax)."""
    ten_length: wp.array
    """Tendon lengths (nworld, ntendon) (mjData's ten_length)."""
    ten_J: wp.array
    """Tendon Jacobians (nworld, ntendon, nv), zero outside each tendon's dofs (mjData's ten_J, dense)."""
    efc_jdotv: wp.array
    """(dJ/dt) qvel of the connect and weld rows, subtracted from their aref (nworld, njmax); unused elsewhere."""
    efc_Jaref: wp.array
    """J qacc - aref, float64 (nworld, njmax)."""
    efc_Jp: wp.array
    """J times the solver's search direction (nworld, njmax) (scratch)."""
    efc_state: wp.array
    """Each row's state at the solution, numbered as mjtConstraintState (nworld, njmax): 0 satisfied, 1 quadratic
    (an inequality row with Jaref < 0, a friction-loss row with |Jaref| < R frictionloss), 2 and 3 a friction-loss
    row at +frictionloss and -frictionloss (MuJoCo's linear-negative and linear-positive)."""
    efc_rows: wp.array
    """The instantiated rows of each world in row order, the first nefc valid (nworld, njmax)."""
    efc_force: wp.array
    """Constraint forces (nworld, njmax)."""
    solver_active: wp.array
    """The rows active (quadratic or saturated friction loss) at the solver's iterate, in row order, the first
    ``solver_nactive`` valid (nworld, njmax) (solver scratch)."""
    solver_nactive: wp.array
    """Number of active rows at the solver's iterate (nworld,) (solver scratch)."""
    solver_quad: wp.array
    """The quadratic rows at the solver's iterate (the Hessian's), in row order, the first ``solver_nquad`` valid
    (nworld, njmax) (solver scratch)."""
    solver_nquad: wp.array
    """Number of quadratic rows (nworld,) (solver scratch)."""
    solver_hstale: wp.array
    """1 where the Hessian is to be made anew: a solve or island starts, or its quadratic rows changed (nworld,)
    (solver scratch)."""
    solver_Ma: wp.array
    """qM qacc (nworld, nv) (solver scratch)."""
    solver_Mp: wp.array
    """qM times the search direction (nworld, nv) (solver scratch)."""
    solver_grad: wp.array
    """Cost gradient (nworld, nv) (solver scratch)."""
    solver_search: wp.array
    """The negative search direction (nworld, nv) (solver scratch): H^-1 grad for Newton's method; for CG,
    M^-1 grad plus beta times the previous one (Polak-Ribiere)."""
    solver_Mgrad: wp.array
    """H^-1 grad (Newton) or M^-1 grad (CG) at the iterate (nworld, nv) (solver scratch)."""
    solver_gradold: wp.array
    """The previous iterate's gradient, for CG's beta (nworld, nv) (solver scratch)."""
    solver_Mgradold: wp.array
    """The previous iterate's M^-1 grad, for CG's beta (nworld, nv) (solver scratch)."""
    solver_H: wp.array
    """Newton Hessian M + J' D J over active rows, on the pairs ``h_pair_*`` (zeros elsewhere), float64
    (nworld, nv, nv)."""
    solver_qacc: wp.array
    """The solver's iterate, float64 (nworld, nv)."""
    solver_cost: wp.array
    """Primal cost at qacc (nworld,)."""
    solver_niter: wp.array
    """Newton iterations taken this step, summed over the islands (nworld,) (MuJoCo's solver_niter, summed)."""
    solver_improvement: wp.array
    """The last iteration's cost decrease over trace(M) (the island's), for the convergence test (nworld,) (solver
    scratch)."""
    solver_done: wp.array
    """1 where the solver has converged on every island (nworld,)."""
    solver_continue: wp.array
    """1 while some world's solver runs: the condition of the solver loop (1,)."""
    nisland: wp.array
    """Islands of each world (nworld,) (mjData's nisland): the groups of trees that constraint rows join, each
    solved on its own as MuJoCo does; one holding every dof where islands are disabled; 0 without rows."""
    tree_island: wp.array
    """Island of each tree, -1 for a tree without constraint rows (nworld, ntree); islands are numbered by their
    first tree, as MuJoCo's."""
    dof_island: wp.array
    """Island of each dof, -1 for an unconstrained dof, whose qacc is qacc_smooth (nworld, nv)."""
    efc_island: wp.array
    """Island of each instantiated row (nworld, njmax)."""
    tree_parent: wp.array
    """Union-find links between trees while islands are found (nworld, ntree) (scratch)."""
    solver_island: wp.array
    """The island the solver is on (nworld,)."""
    solver_start: wp.array
    """1 where the solver's next pass starts ``solver_island`` (its starting point and gradient) (nworld,)."""
    solver_island_niter: wp.array
    """Iterations on the current island, for its iteration limit (nworld,)."""


def data_fields(m: Model, nworld: int) -> dict[str, tuple[tuple[int, ...], type]]:
    """Shape and dtype of every array field of :class:`Data`."""
    return {
        "time": ((nworld,), float),
        "qpos": ((nworld, m.nq), float),
        "qvel": ((nworld, m.nv), float),
        "xpos": ((nworld, m.nbody), wp.vec3),
        "xquat": ((nworld, m.nbody), wp.vec4),
        "xmat": ((nworld, m.nbody), wp.mat33),
        "xipos": ((nworld, m.nbody), wp.vec3),
        "ximat": ((nworld, m.nbody), wp.mat33),
        "xanchor": ((nworld, m.njnt), wp.vec3),
        "xaxis": ((nworld, m.njnt), wp.vec3),
        "geom_xpos": ((nworld, m.ngeom), wp.vec3),
        "geom_xmat": ((nworld, m.ngeom), wp.mat33),
        "subtree_com": ((nworld, m.nbody), wp.vec3),
        "cinert": ((nworld, m.nbody), vec10),
        "cdof": ((nworld, m.nv), wp.spatial_vector),
        "cvel": ((nworld, m.nbody), wp.spatial_vector),
        "cdof_dot": ((nworld, m.nv), wp.spatial_vector),
        "ctrl": ((nworld, m.nu), float),
        "qfrc_applied": ((nworld, m.nv), float),
        "xfrc_applied": ((nworld, m.nbody), wp.spatial_vector),
        "crb": ((nworld, m.nbody), vec10),
        "qM": ((nworld, m.nv, m.nv), float),
        "qLD": ((nworld, m.nv, m.nv), float),
        "cacc": ((nworld, m.nbody), wp.spatial_vector),
        "cfrc_int": ((nworld, m.nbody), wp.spatial_vector),
        "cfrc_body": ((nworld, m.nbody), wp.spatial_vector),
        "cfrc_ext": ((nworld, m.nbody), wp.spatial_vector),
        "cfrc_xfrc": ((nworld, m.nbody), wp.spatial_vector),
        "qfrc_bias": ((nworld, m.nv), float),
        "qfrc_passive": ((nworld, m.nv), float),
        "actuator_force": ((nworld, m.nu), float),
        "qfrc_actuator": ((nworld, m.nv), float),
        "qfrc_xfrc": ((nworld, m.nv), float),
        "qfrc_smooth": ((nworld, m.nv), float),
        "qacc": ((nworld, m.nv), float),
        "qH": ((nworld, m.nv, m.nv), float),
        "qacc_euler": ((nworld, m.nv), float),
        "qacc_smooth": ((nworld, m.nv), float),
        "qacc_warmstart": ((nworld, m.nv), float),
        "qfrc_constraint": ((nworld, m.nv), float),
        "qfrc_total": ((nworld, m.nv), float),
        "ncon": ((nworld,), int),
        "contact_dist": ((nworld, m.nconmax), float),
        "contact_pos": ((nworld, m.nconmax), wp.vec3),
        "contact_frame": ((nworld, m.nconmax), wp.mat33),
        "contact_active": ((nworld, m.nconmax), int),
        "contact_geom": ((nworld, m.nconmax), wp.vec2i),
        "cand_geom": ((nworld, max(m.ncand, 1)), int),
        "body_contact": ((nworld, m.nbody), int),
        "nefc": ((nworld,), int),
        "efc_J": ((nworld, m.njmax, m.nv), float),
        "efc_pos": ((nworld, m.njmax), float),
        "efc_margin": ((nworld, m.njmax), float),
        "efc_active": ((nworld, m.njmax), int),
        "efc_R": ((nworld, m.njmax), float),
        "efc_D": ((nworld, m.njmax), float),
        "efc_jdotv": ((nworld, m.njmax), float),
        "ten_length": ((nworld, max(1, m.ntendon)), float),
        "ten_J": ((nworld, max(1, m.ntendon), m.nv), float),
        "efc_aref": ((nworld, m.njmax), float),
        "efc_Jaref": ((nworld, m.njmax), wp.float64),
        "efc_Jp": ((nworld, m.njmax), wp.float64),
        "efc_state": ((nworld, m.njmax), int),
        "efc_rows": ((nworld, m.njmax), int),
        "efc_force": ((nworld, m.njmax), float),
        "solver_active": ((nworld, m.njmax), int),
        "solver_nactive": ((nworld,), int),
        "solver_quad": ((nworld, m.njmax), int),
        "solver_nquad": ((nworld,), int),
        "solver_hstale": ((nworld,), int),
        "solver_Ma": ((nworld, m.nv), wp.float64),
        "solver_Mp": ((nworld, m.nv), wp.float64),
        "solver_grad": ((nworld, m.nv), wp.float64),
        "solver_search": ((nworld, m.nv), wp.float64),
        "solver_Mgrad": ((nworld, m.nv), wp.float64),
        "solver_gradold": ((nworld, m.nv), wp.float64),
        "solver_Mgradold": ((nworld, m.nv), wp.float64),
        "solver_qacc": ((nworld, m.nv), wp.float64),
        "solver_H": ((nworld, m.nv, m.nv), wp.float64),
        "solver_cost": ((nworld,), wp.float64),
        "solver_niter": ((nworld,), int),
        "solver_improvement": ((nworld,), wp.float64),
        "solver_done": ((nworld,), int),
        "solver_continue": ((1,), int),
        "nisland": ((nworld,), int),
        "tree_island": ((nworld, max(1, m.ntree)), int),
        "dof_island": ((nworld, m.nv), int),
        "efc_island": ((nworld, m.njmax), int),
        "tree_parent": ((nworld, max(1, m.ntree)), int),
        "solver_island": ((nworld,), int),
        "solver_start": ((nworld,), int),
        "solver_island_niter": ((nworld,), int),
    }


def farray(x, device: str, dtype=float) -> wp.array:
    """A Model constant on ``device``: ``x`` as a contiguous float array (or of ``dtype``, a Warp vector type)."""
    return wp.array(np.ascontiguousarray(x), dtype=dtype, device=device)


def iarray(x, device: str) -> wp.array:
    """A Model constant on ``device``: ``x`` as a contiguous int32 array."""
    return wp.array(np.ascontiguousarray(x, dtype=np.int32), dtype=int, device=device)
