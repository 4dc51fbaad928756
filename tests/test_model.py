"""put_model refuses, naming the element and option, every model feature that wmimic would simulate differently
from MuJoCo (wmimic.support.check_model); each accepted feature is matched against MuJoCo in its stage's tests."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import wmimic
from wmimic.constraint import EfcType

BODY = '<body name="arm" pos="0 0 1"><joint name="hinge" {joint}/><geom size="0.1" fromto="0 0 0 0.3 0 0" ' \
       'type="capsule" {geom}/></body>'


def _model(option="", joint="", body="", extra="", geom=""):
    arm = BODY.format(joint=joint, geom=geom).replace('name="arm"', f'name="arm" {body}')
    return mujoco.MjModel.from_xml_string(f"<mujoco><option {option}/><worldbody>{arm}</worldbody>{extra}</mujoco>")


REFUSED = [
    ({"option": 'integrator="implicit"'}, 'option integrator="implicit": wmimic steps with the Euler and '
     'implicitfast'),
    ({"option": 'integrator="RK4"'}, 'option integrator="RK4"'),
    ({"option": 'density="1.2"'}, "option density=1.2: fluid forces are not simulated"),
    ({"option": 'viscosity="0.001"'}, "option viscosity=0.001: fluid forces"),
    ({"option": 'wind="1 0 0"'}, "option wind=1: fluid forces"),
    ({"option": 'noslip_iterations="3"'}, "option noslip_iterations=3"),
    ({"option": '><flag override="enable"/></option><option'}, 'option flag override="enable": not simulated'),
    ({"body": 'gravcomp="1"'}, "body 'arm': gravcomp=1 is not simulated"),
    ({"extra": '<tendon><fixed name="t" armature="0.1"><joint joint="hinge" coef="1"/></fixed></tendon>'},
     "tendon 't': armature=0.1 is not simulated"),
    ({"option": 'integrator="implicitfast"', "extra": '<tendon><fixed name="t" damping="0.5"><joint joint="hinge" '
                                                      'coef="1"/></fixed></tendon>'},
     "tendon 't': damping=0.5 with the implicitfast integrator is not simulated"),
    ({"extra": '<worldbody><site name="s1" pos="0 0 2"/><site name="s2" pos="1 0 2"/><geom name="drum" '
               'pos="0.5 0 2.1" size="0.05"/></worldbody><tendon><spatial name="rope"><site site="s1"/>'
               '<geom geom="drum"/><site site="s2"/></spatial></tendon>'},
     "tendon 'rope': wrapping around a sphere or cylinder is not simulated"),
    ({"extra": '<worldbody><site name="tip" pos="0 0 2"/><body name="b2"><freejoint/><geom size=".1"/>'
               '<site name="s2"/></body></worldbody><equality><weld name="glue" site1="tip" site2="s2"/></equality>'},
     "equality 'glue' \\(weld\\): site semantics are not simulated"),
    ({"extra": '<tendon><fixed name="t1"><joint joint="hinge" coef="1"/></fixed><fixed name="t2"><joint '
               'joint="hinge" coef="2"/></fixed></tendon><equality><tendon name="tie" tendon1="t1" tendon2="t2"/>'
               '</equality>'}, "equality 'tie' \\(tendon\\): not simulated"),
    ({"extra": '<worldbody><geom name="floor" type="plane" size="0 0 1"/></worldbody><contact><pair name="p" '
               'geom1="floor" geom2="g" friction="1 0.5 0.005 0.0001 0.0001"/></contact>', "geom": 'name="g"'},
     "contact pair 'p' \\(geoms 'floor' and 'g'\\): friction 1 0.5: two different tangential frictions"),
    ({"extra": '<worldbody><geom name="floor" type="plane" size="0 0 1"/></worldbody><contact><pair '
               'geom1="floor" geom2="g" solreffriction="0.02 1"/></contact>', "geom": 'name="g"'},
     "contact pair '#0' .*: solreffriction is not simulated"),
    ({"geom": 'name="g" adhesion="5"'}, "geom 'g': adhesion=5 is not simulated"),
    ({"extra": '<worldbody><geom name="floor" type="plane" size="0 0 1"/></worldbody><contact><pair name="sticky" '
               'geom1="floor" geom2="g" adhesion="2"/></contact>', "geom": 'name="g"'},
     "contact pair 'sticky': adhesion=2 is not simulated"),
    ({"extra": '<worldbody><body name="target" mocap="true" pos="1 0 1"><geom size="0.1"/></body></worldbody>'},
     "body 'target': mocap bodies are not supported"),
]


@pytest.mark.parametrize("parts,message", REFUSED, ids=[m.split(":")[0][:40] for _, m in REFUSED])
def test_refused(parts, message):
    mjm = _model(**parts)
    with pytest.raises(ValueError, match=message):
        wmimic.put_model(mjm, device="cpu")


def test_all_problems_in_one_message():
    mjm = _model(option='integrator="RK4" density="1"', body='gravcomp="0.5"')
    with pytest.raises(ValueError, match='integrator="RK4".*density=1.*gravcomp=0.5'):
        wmimic.put_model(mjm, device="cpu")


@pytest.mark.parametrize("parts", [
    {},
    {"option": '><flag energy="enable" fwdinv="enable"/></option><option'},
    {"option": '><flag frictionloss="disable"/></option><option', "joint": 'frictionloss="0.5"'},
    {"option": '><flag equality="disable"/></option><option',
     "extra": '<equality><joint joint1="hinge"/></equality>'},
    {"extra": '<sensor><jointpos joint="hinge"/></sensor>'},
    {"extra": '<tendon><fixed name="t" limited="true" range="-1 1"><joint joint="hinge" coef="2"/></fixed></tendon>'},
    {"option": 'integrator="Euler" solver="CG"', "joint": 'damping="1" stiffness="2" armature="0.1"'},
])
def test_accepted(parts):
    wmimic.put_model(_model(**parts), device="cpu")


def test_shipped_character_accepted():
    wmimic.put_model(wmimic.load_mjcf(wmimic.character_path("humanoid")), device="cpu")


SOLVER_XML = """<mujoco><option timestep="0.002" solver="{solver}"/>
<worldbody><geom type="plane" size="0 0 1"/>
  <body name="arm" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0" range="-1 1" damping="0.5"/>
    <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" contype="0" conaffinity="0"/>
    <body pos="0.4 0 0"><joint name="elbow" type="hinge" axis="0 1 0" range="-2 0.5" actuatorfrcrange="-1.5 1.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="0" conaffinity="0"/></body></body>
  <body name="box" pos="1 0 0.3" euler="0.3 0.2 0.1"><freejoint/>
    <geom type="box" size="0.1 0.08 0.05" conaffinity="0"/></body>
  <body name="ball" pos="-0.6 0 0.2"><freejoint/><geom type="sphere" size="0.07" conaffinity="0"/></body>
</worldbody>
<actuator><position joint="shoulder" kp="40" kv="2" ctrlrange="-1 1"/><velocity joint="elbow" kv="3"/>
  <general joint="elbow" gainprm="2" biasprm="0 -1 -0.5" biastype="affine" gear="1.5"/></actuator>
</mujoco>"""


def _side_by_side(mjm, seed, scale, ctrl):
    """wmimic's model and one world beside a MuJoCo MjData, both at qpos0 with the same random velocities (normal,
    times ``scale``) and controls."""
    m = wmimic.put_model(mjm, device="cpu")
    d = wmimic.make_data(m, 1)
    x = mujoco.MjData(mjm)
    x.qvel[:] = np.random.default_rng(seed).normal(size=mjm.nv) * scale
    x.ctrl[:] = ctrl
    d.qpos.assign(x.qpos[None])
    d.qvel.assign(x.qvel[None])
    d.ctrl.assign(x.ctrl[None])
    return m, d, x


@pytest.mark.parametrize("solver,integrator", [("Newton", "Euler"), ("CG", "Euler"), ("PGS", "Euler"),
                                               ("Newton", "implicitfast")])
def test_friction_loss_steps_as_mujoco(solver, integrator):
    """Joint friction loss (MuJoCo's friction-loss rows: the force of each saturates at +-frictionloss) on the
    hinges and the free box, for 300 steps next to mj_step with each solver (and implicitfast): the arm swings
    against the friction, slipping and sticking, the box lands and slides; the friction-loss rows' forces as
    MuJoCo's at every step."""
    xml = SOLVER_XML.format(solver=solver)
    for old, new in [('solver=', f'integrator="{integrator}" solver='),
                     ('damping="0.5"/>', 'damping="0.5" frictionloss="0.8"/>'),
                     ('range="-2 0.5"', 'range="-2 0.5" frictionloss="0.3"'),
                     ('<freejoint/>', '<joint type="free" frictionloss="0.05"/>')]:
        xml = xml.replace(old, new, 1)  # the box's free joint, not the ball's
    mjm = mujoco.MjModel.from_xml_string(xml)
    assert np.count_nonzero(mjm.dof_frictionloss) == 8
    m, d, x = _side_by_side(mjm, 0, 0.5, [0.3, -1.0, 0.5])
    assert m.nfriction == 8
    worst, force_err, saturated = 0.0, [], 0
    loss = mjm.dof_frictionloss[mjm.dof_frictionloss > 0]
    for _ in range(300):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)  # x.efc_force is this step's
        worst = max(worst, float(np.abs(d.qpos.numpy()[0] - x.qpos).max()))
        ref = x.efc_force[x.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF]
        force_err.append(float(np.abs(d.efc_force.numpy()[0][m.njmax - m.nfriction:] - ref).max()))
        saturated += int(np.sum(np.isclose(np.abs(ref), loss, rtol=1e-6)))
    assert worst < 1e-4, f"{solver}: qpos {worst:.2e} from MuJoCo's"
    # within 0.5% of the largest frictionloss (MuJoCo's CG and PGS stop at its tolerance short of the solution) but
    # at the odd step where a dof sticks or starts to slip (its force jumps there: implicitfast, one step in 300)
    err = np.quantile(force_err, 0.99)
    assert err < 5e-3 * loss.max(), f"{solver}: friction-loss forces {err:.2e} from MuJoCo's"
    assert saturated > 100, "the friction should saturate (slip) in many steps"


@pytest.mark.parametrize("solver", ["Newton", "CG", "PGS"])
def test_accepted_solvers_and_actuators_step_as_mujoco(solver):
    """Position, velocity and general (affine) actuators, joint limits and a box and a ball landing on the floor,
    for 300 steps (0.6 s) next to mj_step with each of MuJoCo's solvers (the problem has one solution, which
    wmimic's Newton solver finds). The elbow's two actuators are clamped together by its ``actuatorfrcrange`` in
    some of the steps."""
    mjm = mujoco.MjModel.from_xml_string(SOLVER_XML.format(solver=solver))
    m, d, x = _side_by_side(mjm, 0, 0.5, [0.8, -1.0, 0.5])
    worst, clamped = 0.0, 0
    for _ in range(300):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
        worst = max(worst, float(np.abs(d.qpos.numpy()[0] - x.qpos).max()))
        clamped += int(abs(x.qfrc_actuator[1]) >= 1.5)
    assert x.ncon >= 4  # the box and the ball rest on the floor
    assert 0 < clamped < 300
    assert worst < 1e-4, f"{solver}: qpos {worst:.2e} from MuJoCo's"


TRUNCATED_XML = """<mujoco><option timestep="0.002" {option}/>
<worldbody><geom type="plane" size="5 5 0.1"/>
  <body name="torso" pos="0 0 1"><freejoint/><geom type="capsule" fromto="0 0 -0.2 0 0 0.2" size="0.1"/>
    <body name="arm" pos="0 0 0.2"><joint type="ball" range="0 1.2"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 -0.3" size="0.05"/>
      <body name="fore" pos="0.3 0 -0.3"><joint name="elbow" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="box" size="0.06 0.06 0.15" pos="0 0 -0.15"/></body></body>
    <body name="leg" pos="0 0 -0.2"><joint name="hip" type="hinge" axis="1 0 0" range="-0.5 0.5"/>
      <geom type="sphere" size="0.08" pos="0 0 -0.2"/></body></body>
</worldbody>
<actuator><motor joint="elbow" ctrlrange="-5 5"/><motor joint="hip" ctrlrange="-5 5"/></actuator>
</mujoco>"""


@pytest.mark.parametrize("case", ["one tree, iterations 1", "one tree, 3 iterations of 2 points",
                                  "three trees as one island, iterations 1", "three trees in islands, iterations 1",
                                  "a pile of boxes in islands, 2 iterations of 3 points",
                                  "three trees in islands, CG, iterations 10"])
def test_truncated_newton_solves_as_mujoco(case):
    """A solve cut short by the model's ``iterations`` or ``ls_iterations`` (as fast RL settings do) ends where
    MuJoCo's does: MuJoCo's line search (its Newton steps, bracket and tolerance), its convergence test (the
    Newton decrement over trace(M)) and its rule that a step of 0 ends the solve, on each island apart. A one-tree
    character falls onto the floor and onto itself, or SOLVER_XML's arm, box and ball move with MuJoCo's islands
    off or on (the arm's limits, the box's and the ball's contacts make up to three islands; a tree without rows
    keeps qacc_smooth); at each of 300 steps both solve from MuJoCo's state (rounded to float32), and qacc, the
    iteration count (summed over islands) and the islands (each dof's, and the rows') are compared. wmimic's former
    exact line search ended 0.03 and 0.54 off on the first two in qacc relative to its largest entry; its former
    solve of a world at once 0.23 off on the fourth. On tests/models/blocks.xml, boxes, a capsule and balls whose
    contacts with each other join their trees into islands (several in most steps), that solve was 0.27 off and
    had MuJoCo's iteration count in 58 of 300 steps. With solver="CG", MuJoCo's conjugate gradient (M-preconditioned,
    Polak-Ribiere), where wmimic's Newton solve of a CG model was 1.4e-2 off at 10 iterations."""
    islands = "in islands" in case
    if case.startswith("a pile"):
        from conftest import TESTS
        xml = (TESTS / "models" / "blocks.xml").read_text().replace(
            '<option timestep="0.002"/>', '<option timestep="0.002" iterations="2" ls_iterations="3"/>')
        mjm = mujoco.MjModel.from_xml_string(xml)
        m, d, x = _side_by_side(mjm, 3, 0.3, np.zeros(0))
    elif case.startswith("three trees"):
        xml = SOLVER_XML.format(solver="CG" if "CG" in case else "Newton").replace(
            "/>", (' iterations="10">' if "CG" in case else ' iterations="1" ls_iterations="4">')
            + ("" if islands else '<flag island="disable"/>')
            + "</option>", 1)
        mjm = mujoco.MjModel.from_xml_string(xml)
        m, d, x = _side_by_side(mjm, 0, 0.5, np.float32([0.8, -1.0, 0.5]))
    else:
        option = 'iterations="1" ls_iterations="4"' if case.endswith("iterations 1") else (
            'tolerance="1e-12" iterations="3" ls_iterations="2"')
        mjm = mujoco.MjModel.from_xml_string(TRUNCATED_XML.format(option=option))
        m, d, x = _side_by_side(mjm, 1, 0.3, np.float32([2.3, -1.7]))
    worst, same_niter, solved, truncated, several = 0.0, 0, 0, 0, 0
    for _ in range(300):
        for f in (x.qpos, x.qvel, x.qacc_warmstart):
            f[:] = f.astype(np.float32)
        d.qpos.assign(x.qpos[None])
        d.qvel.assign(x.qvel[None])
        d.qacc_warmstart.assign(x.qacc_warmstart[None])
        wmimic.forward(m, d)
        mujoco.mj_forward(mjm, x)
        if x.nefc:
            solved += 1
            worst = max(worst, float(np.abs(d.qacc.numpy()[0] - x.qacc).max() / (np.abs(x.qacc).max() + 1.0)))
            nisland = max(1, x.nisland) if islands else 1
            same_niter += int(d.solver_niter.numpy()[0] == x.solver_niter[:nisland].sum())
            truncated += int(any(x.solver_niter[i] == mjm.opt.iterations
                                 or x.solver[i * mujoco.mjNSOLVER].neval == mjm.opt.ls_iterations
                                 for i in range(nisland)))
            if islands:
                several += int(x.nisland > 1)
                assert d.nisland.numpy()[0] == x.nisland
                np.testing.assert_array_equal(d.dof_island.numpy()[0], x.dof_island)
                rows = d.efc_rows.numpy()[0, :x.nefc]
                np.testing.assert_array_equal(np.sort(d.efc_island.numpy()[0, rows]), np.sort(x.efc_island[:x.nefc]))
        mujoco.mj_step(mjm, x)
    assert solved > 200 and truncated > (20 if "CG" in case else 50), "the solve should be cut short in many steps"
    assert not islands or several > 100, "several islands should be solved apart in many steps"
    assert worst < 1e-3, f"qacc {worst:.2e} from MuJoCo's (relative to its largest entry)"
    # CG's gradient falls to 1e-14 (below tolerance) at MuJoCo's exact termination, to float32's floor in wmimic
    # (above it), which then stops an iteration later, on the improvement
    enough = 0.6 if "CG" in case else 0.9
    assert same_niter >= enough * solved, f"MuJoCo's iteration count in {same_niter} of {solved} solves"


@pytest.mark.parametrize("flag", [f for f in mujoco.mjtDisableBit.__members__ if f != "mjNDISABLE"])
def test_disable_flags_step_as_mujoco(flag):
    """Every disable flag, set alone on the model above: 100 steps next to mj_step (the flags wmimic reads change
    its step as MuJoCo's; the others, about features it refuses or collision algorithms for shapes it does not
    have, change neither)."""
    mjm = mujoco.MjModel.from_xml_string(SOLVER_XML.format(solver="Newton"))
    mjm.opt.disableflags |= int(mujoco.mjtDisableBit.__members__[flag])
    # the position actuator's target is beyond the shoulder's range (clampctrl)
    m, d, x = _side_by_side(mjm, 1, 0.5, [2.0, -1.0, 0.5])
    for _ in range(100):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
    err = float(np.abs(d.qpos.numpy()[0] - x.qpos).max())
    assert err < 1e-4, f"{flag}: qpos {err:.2e} from MuJoCo's"


IMPLICITFAST_XML = """<mujoco><option timestep="0.004" integrator="implicitfast"/>
<worldbody><geom type="plane" size="0 0 1"/>
  <body name="base" pos="0 0 0.5"><freejoint/><geom type="box" size="0.1 0.1 0.1"/>
    <body name="arm" pos="0.1 0 0"><joint name="shoulder" type="hinge" axis="0 1 0" range="-1 1" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" contype="0" conaffinity="0"/>
      <body pos="0.4 0 0"><joint name="elbow" type="hinge" axis="0 1 0" damping="0.2"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="0" conaffinity="0"/>
        <body pos="0.3 0 0"><joint name="wrist" type="ball" damping="0.1"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03" contype="0" conaffinity="0"/></body></body></body>
  </body>
</worldbody>
<actuator><position joint="shoulder" kp="40" kv="4" ctrlrange="-1 1"/><velocity joint="elbow" kv="3"/>
  <position joint="elbow" kp="20" kv="2" {limit}/>
  <position joint="wrist" kp="5" kv="1" gear="1 0 0"/><position joint="wrist" kp="5" kv="1" gear="0 0.6 0.8"/>
  <motor joint="wrist" gear="0 0 1"/></actuator>
</mujoco>"""


JOINT_CLAMP = ("joint", 'actuatorfrcrange="-0.6 0.6"')


@pytest.mark.parametrize("limit", ["", 'forcelimited="true" forcerange="-0.5 0.5"', JOINT_CLAMP],
                         ids=["free", "clamped", "joint-clamped"])
def test_implicitfast_steps_as_mujoco(limit):
    """The implicitfast integrator: joint damping and the velocity gains of position and velocity actuators on
    hinges and a ball joint (one along a skew gear) integrated implicitly, as mj_implicit without the Coriolis
    derivative; a box with an arm lands on the floor, 300 steps (1.2 s) next to mj_step. In the clamped case the
    elbow's second actuator saturates, and MuJoCo leaves a saturated actuator's velocity gain out of the matrix;
    in the joint-clamped case the elbow's ``actuatorfrcrange`` clamps the sum of its two actuators, and MuJoCo
    leaves both velocity gains out while it does."""
    xml = IMPLICITFAST_XML.format(limit="" if limit == JOINT_CLAMP else limit)
    if limit == JOINT_CLAMP:
        xml = xml.replace('name="elbow" type="hinge"', f'name="elbow" type="hinge" {limit[1]}')
    mjm = mujoco.MjModel.from_xml_string(xml)
    m, d, x = _side_by_side(mjm, 2, 2.0, [0.8, -1.0, 1.5, 0.3, -0.4, 0.2])
    assert m.implicitfast
    worst, clamped = 0.0, 0
    elbow = mjm.jnt_dofadr[mjm.joint("elbow").id]
    for _ in range(300):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
        worst = max(worst, float(np.abs(d.qpos.numpy()[0] - x.qpos).max()))
        if limit == JOINT_CLAMP:
            clamped += int(abs(x.qfrc_actuator[elbow]) >= 0.6)
        else:
            clamped += int(limit != "" and abs(x.actuator_force[2]) >= 0.5)
    assert x.ncon >= 1
    assert (clamped > 0) == (limit != "")
    assert limit != JOINT_CLAMP or clamped < 300  # the joint's sum is clamped in some steps, not all
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"
    # the same model stepped with Euler differs from MuJoCo's implicitfast: the test tells them apart
    mjm.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
    e = wmimic.put_model(mjm, device="cpu")
    de = wmimic.make_data(e, 1)
    y = mujoco.MjData(mjm)
    y.qvel[:] = np.random.default_rng(2).normal(size=mjm.nv) * 2.0
    de.qpos.assign(y.qpos[None])
    de.qvel.assign(y.qvel[None])
    de.ctrl.assign(x.ctrl[None])
    for _ in range(300):
        wmimic.step(e, de)
    euler = de.qpos.numpy()[0]
    assert not np.all(np.isfinite(euler)) or float(np.abs(euler - x.qpos).max()) > 100 * worst


LIMIT_MARGIN_XML = """<mujoco><option timestep="0.002"/><worldbody>
  <body name="upper" pos="0 0 1"><joint name="shoulder" type="ball" range="0 1.0" margin="0.15"/>
    <geom type="capsule" fromto="0 0 0 0.3 0 -0.2" size="0.04"/>
    <body pos="0.3 0 -0.2"><joint name="elbow" type="hinge" axis="0 1 0" range="-1.2 0.4" margin="0.1"
        solreflimit="0.03 0.8" solimplimit="0.8 0.95 0.05"/>
      <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03"/>
      <body pos="0.25 0 0"><joint name="slider" type="slide" axis="1 0 0" range="-0.05 0.05" margin="0.02"/>
        <geom type="box" size="0.05 0.03 0.03"/></body></body></body>
</worldbody></mujoco>"""


def test_joint_limit_margins_as_mujoco():
    """Joint limits with a margin (ball, hinge, slide): a limit's row exists within the margin before the limit is
    reached, with MuJoCo's impedance there; random states near the limits give MuJoCo's rows and qacc, then 100
    steps (0.2 s) as MuJoCo's (after 200 the swinging chain's limits make MuJoCo differ from itself by 3e-5 for a
    1e-6 change of the velocities)."""
    mjm = mujoco.MjModel.from_xml_string(LIMIT_MARGIN_XML)
    m = wmimic.put_model(mjm, device="cpu")
    rng = np.random.default_rng(4)
    nworld = 8
    qpos = np.tile(mjm.qpos0, (nworld, 1))
    for w in range(nworld):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.85, 1.05)  # the ball's range is 1 rad, its margin 0.15
        mujoco.mju_axisAngle2Quat(qpos[w, :4], axis / np.linalg.norm(axis), angle)
        qpos[w, 4] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.45) + (-0.4 if w % 2 else 0.0)
        qpos[w, 5] = rng.uniform(-0.065, 0.065)
    qvel = rng.normal(size=(nworld, mjm.nv)) * 0.5
    d = wmimic.make_data(m, nworld)
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    wmimic.forward(m, d)
    within = 0
    for w in range(nworld):
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:] = qpos[w], qvel[w]
        mujoco.mj_forward(mjm, x)
        within += int(np.sum((x.efc_pos > 0) & (x.efc_pos < x.efc_margin)))
        active = d.efc_active.numpy()[w].astype(bool)
        assert active.sum() == x.nefc, f"world {w}: {active.sum()} rows, MuJoCo has {x.nefc}"
        np.testing.assert_allclose(d.efc_pos.numpy()[w][active], x.efc_pos, atol=1e-5)
        np.testing.assert_allclose(d.efc_D.numpy()[w][active], x.efc_D, rtol=1e-4)
        np.testing.assert_allclose(d.efc_aref.numpy()[w][active], x.efc_aref, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(d.qacc.numpy()[w], x.qacc, rtol=1e-3, atol=1e-3 * np.abs(x.qacc).max())
    assert within >= 4, "some rows should be within their margin, short of the limit"
    worst, _ = _steps_beside_mujoco(mjm, m, d, qpos, qvel, 100)
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


def _steps_beside_mujoco(mjm, m, d, qpos, qvel, nstep):
    """Sets ``d``'s worlds to (qpos, qvel) (warm start zeroed) and steps them ``nstep`` times beside MjData started
    the same; returns the largest qpos difference at the end and the MjData."""
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    d.qacc_warmstart.zero_()
    xs = []
    for q, v in zip(qpos, qvel):
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:] = q, v
        xs.append(x)
    for _ in range(nstep):
        wmimic.step(m, d)
        for x in xs:
            mujoco.mj_step(mjm, x)
    return max(float(np.abs(d.qpos.numpy()[w] - x.qpos).max()) for w, x in enumerate(xs)), xs


def test_tendon_limits_step_as_mujoco():
    """Tendons (tests/models/tendon.xml: a fixed hamstring on each leg, one across the two hips, one without limits,
    and a spatial tendon from the torso over both shins with a pulley; springs, one with a dead band, dampers and
    friction loss on some): from 8 random states, ten_length and ten_J, the tendon-limit rows (J, dist, D, aref),
    the tendons' friction-loss forces and qacc as MuJoCo's, then 100 steps next to mj_step."""
    from conftest import TESTS, random_qpos
    mjm = mujoco.MjModel.from_xml_path(str(TESTS / "models" / "tendon.xml"))
    rng = np.random.default_rng(3)
    qpos = np.stack([random_qpos(mjm, rng, 1.5) for _ in range(8)])
    qpos[:, :3] = mjm.qpos0[:3]
    qpos[:, 2] -= rng.uniform(0.0, 0.3, 8)
    qvel = rng.normal(size=(8, mjm.nv))
    m = wmimic.put_model(mjm, device="cpu")
    assert m.ntendonlimit == 8
    d = wmimic.make_data(m, 8)
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    wmimic.forward(m, d)
    nrows, nstrap = 0, 0
    for w in range(8):
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:] = qpos[w], qvel[w]
        mujoco.mj_forward(mjm, x)
        assert d.nefc.numpy()[w] == x.nefc
        err = np.linalg.norm(d.qacc.numpy()[w] - x.qacc) / (np.linalg.norm(x.qacc) + 1)
        assert err < 1e-4, f"world {w}: qacc relative error {err:.2e}"
        ours = [r for r in range(m.nlimit, m.nlimit + m.ntendonlimit) if d.efc_active.numpy()[w, r]]
        ref = np.flatnonzero(x.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON)
        np.testing.assert_allclose(d.ten_length.numpy()[w], x.ten_length, atol=1e-6)
        ten_J = np.zeros((mjm.ntendon, mjm.nv))  # MuJoCo's is sparse
        for t in range(mjm.ntendon):
            cols = slice(mjm.ten_J_rowadr[t], mjm.ten_J_rowadr[t] + mjm.ten_J_rownnz[t])
            ten_J[t, mjm.ten_J_colind[cols]] = x.ten_J[cols]
        np.testing.assert_allclose(d.ten_J.numpy()[w], ten_J, atol=1e-6)
        fric = x.efc_force[x.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON]
        np.testing.assert_allclose(d.efc_force.numpy()[w][m.njmax - m.nfriction:], fric, atol=1e-3)
        assert len(ours) == len(ref)
        nrows += len(ref)
        nstrap += int(np.sum(x.efc_id[ref] == mjm.tendon("strap").id))
        for r, i in zip(ours, ref):  # both in tendon order, lower side first
            np.testing.assert_allclose(d.efc_J.numpy()[w, r], x.efc_J.reshape(x.nefc, mjm.nv)[i], atol=1e-6)
            np.testing.assert_allclose(d.efc_pos.numpy()[w, r], x.efc_pos[i], atol=1e-6)
            np.testing.assert_allclose(d.efc_D.numpy()[w, r], x.efc_D[i], rtol=1e-4)
            np.testing.assert_allclose(d.efc_aref.numpy()[w, r], x.efc_aref[i], rtol=1e-4, atol=1e-4)
    assert nrows >= 4 and nstrap >= 1, "the states should reach the tendons' limits, the spatial one's too"
    worst, _ = _steps_beside_mujoco(mjm, m, d, qpos, qvel, 100)
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


def test_equality_constraints_step_as_mujoco():
    """Connect (a closed loop), weld (relpose, torquescale), joint (polynomial coupling, and a lock on one joint)
    equality constraints and an inactive one (tests/models/equality.xml): from 4 random states far from satisfying
    them, the equality rows (J, pos, R, aref with MuJoCo 4.0's (dJ/dt) qvel) and qacc as MuJoCo's; from 4 states
    near qpos0, 300 steps (0.6 s, the welded box landing on the floor) next to mj_step. (Later a contact that one
    of the two makes a step before the other parts them.)"""
    from conftest import TESTS, random_qpos
    mjm = mujoco.MjModel.from_xml_path(str(TESTS / "models" / "equality.xml"))
    m = wmimic.put_model(mjm, device="cpu")
    assert m.neq == 4  # the inactive connect makes no rows
    ours = np.flatnonzero(m.host["efc_type"] == EfcType.EQUALITY)
    assert len(ours) == 3 + 6 + 1 + 1
    rng = np.random.default_rng(5)
    qvel = rng.normal(size=(4, mjm.nv)) * 0.5
    near = np.tile(mjm.qpos0, (4, 1))
    for j in np.flatnonzero(mjm.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        near[:, mjm.jnt_qposadr[j]:mjm.jnt_qposadr[j] + 3] += rng.normal(size=(4, 3)) * 0.002
    far = np.stack([random_qpos(mjm, rng, 0.3) for _ in range(4)])
    d = wmimic.make_data(m, 4)
    d.qpos.assign(far)
    d.qvel.assign(qvel)
    wmimic.forward(m, d)
    for w in range(4):
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:] = far[w], qvel[w]
        mujoco.mj_forward(mjm, x)
        ref = np.flatnonzero(x.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        np.testing.assert_allclose(d.efc_J.numpy()[w][ours], x.efc_J.reshape(x.nefc, mjm.nv)[ref], atol=1e-6)
        np.testing.assert_allclose(d.efc_pos.numpy()[w][ours], x.efc_pos[ref], atol=1e-6)
        np.testing.assert_allclose(d.efc_R.numpy()[w][ours], x.efc_R[ref], rtol=1e-5)
        np.testing.assert_allclose(d.efc_aref.numpy()[w][ours], x.efc_aref[ref], rtol=1e-5, atol=2e-3)
        err = np.linalg.norm(d.qacc.numpy()[w] - x.qacc) / (np.linalg.norm(x.qacc) + 1)
        assert err < 1e-4, f"world {w}: qacc relative error {err:.2e}"
    worst, xs = _steps_beside_mujoco(mjm, m, d, near, qvel, 300)
    assert sum(x.ncon for x in xs) > 0
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"
