"""Contacts and joint limits against MuJoCo: the contact set, one forward (qacc, per-contact forces), 50-step
trajectories, and physical checks (a dropped humanoid comes to rest where MuJoCo's does; a box sticks or slides on a
tilted-gravity slope as MuJoCo's does). States come from MuJoCo rollouts of the humanoid under PD control."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, MODELS, TESTS, random_qpos, reference_pd_ctrl

import wmimic

DROP = str(TESTS / "models" / "drop.xml")
SELF = {"pile": str(TESTS / "models" / "pile.xml"), "fold": str(TESTS / "models" / "fold.xml"),
        "blocks": str(TESTS / "models" / "blocks.xml"), "humanoid_hinge": wmimic.character_path("humanoid_hinge"),
        "pairs": str(TESTS / "models" / "pairs.xml")}
"""Models whose bodies collide with each other: sphere-sphere, sphere-capsule, sphere-box, capsule-capsule, capsule-box
and box-box pairs (blocks is a pile of boxes; humanoid_hinge is the shipped self-colliding character; pairs has
explicit <pair> elements)."""
CONTACT_ATOL = 1e-5
"""Contact positions, normals and dist."""
QACC_RTOL = 1e-3
"""qacc and per-contact force sums, relative to MuJoCo's norm + 1; or, where larger, SENSITIVITY times MuJoCo's own
change when qpos moves by one float32 rounding (1e-7 relative). Stiff contact problems (impedance width 1 mm,
Hessian condition near 1e6) turn a 1e-7 change of the state into up to 2e-3 of qacc in MuJoCo itself, and wmimic's
state is float32."""
SENSITIVITY = 3.0


def _rel(ours, ref):
    return float(np.linalg.norm(np.asarray(ours) - ref) / (np.linalg.norm(ref) + 1.0))


@functools.cache
def _humanoid_states():
    """States of MuJoCo rollouts of the humanoid under PD control: standing, one foot lifted, pushed over and
    falling, and lying on the ground. Returns {scenario: [(qpos, qvel, ctrl, qacc_warmstart), ...]}."""
    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    m = wmimic.put_model(mjm, device="cpu")
    lift = np.zeros(m.nact)
    hip = m.host["jnt_actadr"][mjm.joint("right_hip").id]
    knee = m.host["jnt_actadr"][mjm.joint("right_knee").id]
    lift[hip + 1] = -0.9  # right thigh forward (about -y... the hinge axes are -y, the ball's y is +y)
    lift[knee] = -1.2
    scenarios = {
        "standing": (np.zeros(m.nact), None, [0.2, 0.4]),
        "one_foot": (lift, None, [0.25, 0.35]),
        "falling": (np.zeros(m.nact), (3, np.array([0, 0, 0, 150.0, 40.0, 0])), [0.45, 0.7]),
        "lying": (np.zeros(m.nact), (3, np.array([0, 0, 0, 150.0, 40.0, 0])), [2.5, 3.0]),
    }
    out = {}
    for name, (action, push, times) in scenarios.items():
        mjd = mujoco.MjData(mjm)
        mjd.qpos[2] += 0.005
        states = []
        for t in times:
            while mjd.time < t - 1e-9:
                mjd.ctrl[:] = reference_pd_ctrl(mjm, mjd.qpos, action)
                if push is not None:
                    mjd.xfrc_applied[:] = 0
                    if mjd.time < 0.2:
                        mjd.xfrc_applied[push[0]] = push[1]
                mujoco.mj_step(mjm, mjd)
            states.append((mjd.qpos.copy(), mjd.qvel.copy(), mjd.ctrl.copy(), mjd.qacc_warmstart.copy()))
        out[name] = states
    return out


def _random_states(name, n, seed):
    mjm = mujoco.MjModel.from_xml_path(MODELS.get(name, DROP) if name != "drop" else DROP)
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        qpos = random_qpos(mjm, rng, 1.5)
        if name == "drop":
            for j in range(mjm.njnt):
                adr = mjm.jnt_qposadr[j]
                qpos[adr:adr + 3] = mjm.qpos0[adr:adr + 3] + rng.normal(size=3) * 0.05
                qpos[adr + 2] -= 0.12
        states.append((qpos, rng.normal(size=mjm.nv) * 0.3, np.zeros(mjm.nu), np.zeros(mjm.nv)))
    return mjm, states


def _self_states(name, n, seed):
    """Random states of a self-colliding model: the free bodies near their MJCF positions (pile, blocks: 3 cm apart at
    random; fold and humanoid_hinge: the torso lowered by up to 0.4 m so that the limbs reach the floor), random
    orientations and joint angles, so that bodies overlap each other and the floor."""
    mjm = mujoco.MjModel.from_xml_path(SELF[name])
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        qpos = random_qpos(mjm, rng, 1.5)
        for j in range(mjm.njnt):
            if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                adr = mjm.jnt_qposadr[j]
                qpos[adr:adr + 3] = mjm.qpos0[adr:adr + 3] + rng.normal(size=3) * 0.03
                if name in ("fold", "humanoid_hinge"):
                    qpos[adr + 2] -= rng.uniform(0.0, 0.4)
        # humanoid_hinge's position actuators hold the pose (ctrl = the joint's angle), as a PD target would
        ctrl = qpos[mjm.jnt_qposadr[mjm.actuator_trnid[:, 0]]] if mjm.nu else np.zeros(0)
        states.append((qpos, rng.normal(size=mjm.nv) * 0.3, ctrl, np.zeros(mjm.nv)))
    return mjm, states


def _states(case):
    if case in SELF:
        return _self_states(case, 4, {"pile": 11, "fold": 12, "blocks": 13, "humanoid_hinge": 14, "pairs": 15}[case])
    if case.startswith("humanoid/"):
        return mujoco.MjModel.from_xml_path(MODELS["humanoid"]), _humanoid_states()[case.split("/")[1]]
    if case == "hinge_humanoid":
        return _random_states("hinge_humanoid", 4, 7)
    return _random_states("drop", 4, 8)


def _load(mjm, states):
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, len(states))
    for field, k in (("qpos", 0), ("qvel", 1), ("ctrl", 2), ("qacc_warmstart", 3)):
        getattr(d, field).assign(np.stack([s[k] for s in states]))
    mjds = []
    for s in states:
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:], x.ctrl[:], x.qacc_warmstart[:] = s
        mjds.append(x)
    return m, d, mjds


def _sensitivity(mjm, x, rel=1e-7, n=3, seed=0):
    """MuJoCo's largest relative qacc change (norm + 1) over n random +-rel relative changes of qpos."""
    rng = np.random.default_rng(seed)
    y = mujoco.MjData(mjm)
    worst = 0.0
    for _ in range(n):
        y.qpos[:] = x.qpos + rng.choice([-1.0, 1.0], size=mjm.nq) * rel * np.maximum(np.abs(x.qpos), 1e-3)
        y.qvel[:], y.ctrl[:], y.qacc_warmstart[:] = x.qvel, x.ctrl, x.qacc_warmstart
        mujoco.mj_forward(mjm, y)
        worst = max(worst, _rel(y.qacc, x.qacc))
    return worst


def ground_touch(mjm, x) -> np.ndarray:
    """Per body, 1 where one of MuJoCo's contacts (``x`` after mj_forward) pairs one of its geoms with a geom of the
    world body (the floor, a terrain box), on either side of the pair."""
    touch = np.zeros(mjm.nbody, dtype=int)
    b1, b2 = mjm.geom_bodyid[x.contact.geom1], mjm.geom_bodyid[x.contact.geom2]
    touch[b2[b1 == 0]] = 1
    touch[b1[b2 == 0]] = 1
    return touch


def _our_contacts(m, d, w):
    act = d.contact_active.numpy()[w].astype(bool)
    geoms = d.contact_geom.numpy()[w][act]
    g1, g2 = geoms[:, 0], geoms[:, 1]
    return (g1, g2, d.contact_pos.numpy()[w][act], d.contact_frame.numpy()[w][act], d.contact_dist.numpy()[w][act],
            np.flatnonzero(act))


def _match(m, d, w, x):
    """Pairs each MuJoCo contact with ours (same geoms, nearest position); asserts the sets are equal."""
    g1, g2, pos, frame, dist, slots = _our_contacts(m, d, w)
    assert len(g1) == x.ncon, f"world {w}: {len(g1)} contacts, MuJoCo has {x.ncon}"
    pairs = []
    used = set()
    for i in range(x.ncon):
        c = x.contact[i]
        cand = [k for k in range(len(g1)) if {g1[k], g2[k]} == {c.geom1, c.geom2} and k not in used]
        assert cand, f"world {w}: MuJoCo contact {i} between geoms {c.geom1}, {c.geom2} has no counterpart"
        k = min(cand, key=lambda k: np.linalg.norm(pos[k] - c.pos))
        used.add(k)
        pairs.append((i, k))
    return pairs, (pos, frame, dist, slots)


def _assert_contacts_match(m, d, w, x, where=""):
    """World ``w``'s contacts equal MuJoCo's (``x`` after mj_forward): the same set (:func:`_match`), and each
    contact's position, frame and dist within CONTACT_ATOL."""
    pairs, (pos, frame, dist, _) = _match(m, d, w, x)
    for i, k in pairs:
        c = x.contact[i]
        np.testing.assert_allclose(pos[k], c.pos, atol=CONTACT_ATOL, err_msg=f"{where} world {w} contact pos")
        np.testing.assert_allclose(frame[k].reshape(9), c.frame, atol=CONTACT_ATOL, err_msg=f"{where} frame")
        np.testing.assert_allclose(dist[k], c.dist, atol=CONTACT_ATOL, err_msg=f"{where} world {w} dist")


def _rest_pair(xml):
    """The model of ``xml`` at its MJCF pose and at rest, after one forward in wmimic and in MuJoCo."""
    mjm = mujoco.MjModel.from_xml_string(xml)
    m, d, (x,) = _load(mjm, [(mjm.qpos0.copy(), np.zeros(mjm.nv), np.zeros(0), np.zeros(mjm.nv))])
    wmimic.forward(m, d)
    mujoco.mj_forward(mjm, x)
    return mjm, m, d, x


CASES = ["humanoid/standing", "humanoid/one_foot", "humanoid/falling", "humanoid/lying", "hinge_humanoid", "drop",
         "pile", "fold", "blocks", "humanoid_hinge", "pairs"]


@pytest.mark.parametrize("case", CASES)
def test_contacts_match_mujoco(case):
    mjm, states = _states(case)
    m, d, mjds = _load(mjm, states)
    wmimic.forward(m, d)
    total = 0
    for w, x in enumerate(mjds):
        mujoco.mj_forward(mjm, x)
        _assert_contacts_match(m, d, w, x, case)
        total += x.ncon
        np.testing.assert_array_equal(d.body_contact.numpy()[w], ground_touch(mjm, x))
    np.testing.assert_array_equal(d.ncon.numpy(), [x.ncon for x in mjds])
    assert total > 0, f"{case}: the states should touch the ground"
    if case in SELF:
        between = sum(int(np.sum(mjm.geom_bodyid[x.contact.geom1] > 0)) for x in mjds)
        assert between > 0, f"{case}: the states should have contacts between bodies"


@pytest.mark.parametrize("case", CASES)
def test_forward_with_constraints_matches_mujoco(case):
    mjm, states = _states(case)
    m, d, mjds = _load(mjm, states)
    wmimic.forward(m, d)
    for w, x in enumerate(mjds):
        mujoco.mj_forward(mjm, x)
        err = _rel(d.qacc.numpy()[w], x.qacc)
        bound = QACC_RTOL if err < QACC_RTOL else max(QACC_RTOL, SENSITIVITY * _sensitivity(mjm, x))
        assert err < bound, f"{case} world {w}: qacc relative error {err:.2e} ({x.ncon} contacts, nefc {x.nefc})"
        pairs, (_, _, _, slots) = _match(m, d, w, x)
        force = d.efc_force.numpy()[w]
        adr = m.host["con_efcadr"]
        dim = m.host["con_dim"]
        ours = [force[adr[slots[k]]:adr[slots[k]] + (4 if dim[slots[k]] == 3 else 1)].sum() for _, k in pairs]
        ref = [x.efc_force[x.contact[i].efc_address:x.contact[i].efc_address + 2 * (x.contact[i].dim - 1)
                           if x.contact[i].dim > 1 else x.contact[i].efc_address + 1].sum() for i, _ in pairs]
        err = _rel(ours, ref)
        assert err < bound, f"{case} world {w}: per-contact efc_force relative error {err:.2e}"
        assert d.nefc.numpy()[w] == x.nefc, f"{case} world {w}: nefc {d.nefc.numpy()[w]} != {x.nefc}"
        if m.nfriction:  # friction-loss rows: the last nfriction rows, in dof order as MuJoCo's
            ref = x.efc_force[x.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF]
            err = _rel(force[m.njmax - m.nfriction:], ref)
            assert err < bound, f"{case} world {w}: friction-loss efc_force relative error {err:.2e}"
    assert np.all(d.solver_niter.numpy() < m.opt_iterations), "the solver should converge"
    # same convergence test as MuJoCo's Newton solver, so about as many iterations from the same warm start
    ours, ref = d.solver_niter.numpy().mean(), np.mean([x.solver_niter[:max(1, x.nisland)].sum() for x in mjds])
    print(f"{case}: mean Newton iterations {ours:.2f}, MuJoCo {ref:.2f}")
    assert ours <= ref + 0.5, f"{case}: {ours:.2f} Newton iterations per world on average, MuJoCo {ref:.2f}"


def test_constraint_rows_match_mujoco():
    """efc_J, efc_D and efc_aref row by row for the standing humanoid (limits first, then contacts)."""
    mjm, states = _states("humanoid/standing")
    m, d, mjds = _load(mjm, states[:1])
    wmimic.forward(m, d)
    x = mjds[0]
    mujoco.mj_forward(mjm, x)
    rows = np.flatnonzero(d.efc_active.numpy()[0])
    pairs, (_, _, _, slots) = _match(m, d, 0, x)
    order = [r for r in rows if r < m.nlimit]
    for i, k in sorted(pairs):
        order += list(range(m.host["con_efcadr"][slots[k]], m.host["con_efcadr"][slots[k]] + 4))
    assert len(order) == x.nefc
    np.testing.assert_allclose(d.efc_J.numpy()[0][order], x.efc_J.reshape(x.nefc, mjm.nv), atol=1e-5)
    np.testing.assert_allclose(d.efc_D.numpy()[0][order], x.efc_D, rtol=1e-3)
    np.testing.assert_allclose(d.efc_aref.numpy()[0][order], x.efc_aref, rtol=1e-3, atol=1e-3)


@pytest.mark.parametrize("ball,floor", [
    ('priority="1" friction="0.3" solref="0.01 0.5" condim="1"', 'friction="1.2" solref="0.05 1"'),
    ('friction="0.3"', 'priority="2" friction="0.8 0.1 0.1" solref="0.04 1.5" solimp="0.7 0.9 0.01 0.5 2"'),
    ('solmix="0.2" solref="0.01 0.5" solimp="0.8 0.95 0.002 0.3 3"', 'solmix="3" solref="0.03 1"'),
    ('solmix="0" solref="0.01 0.5"', 'solref="0.03 1"'),
    ('solref="-5000 -40"', 'solref="-2000 -90" condim="1"'),
    ('friction="0.4" condim="1"', 'friction="0.9"'),
], ids=["priority_ball", "priority_floor", "solmix", "solmix_zero", "direct_solref", "condim_max"])
def test_contact_parameters_mix_as_mujoco(ball, floor):
    """A ball pressed into the floor with the two geoms' contact parameters differing: the higher priority geom's
    win, else the larger condim and friction and the solmix-weighted solref and solimp (the smaller of two direct
    solrefs). The contact's rows (their count, efc_J, which holds the friction pyramid, efc_D and efc_aref) are
    MuJoCo's."""
    xml = f"""<mujoco><worldbody><geom type="plane" size="0 0 1" {floor}/>
      <body pos="0 0 0.095"><freejoint/><geom size="0.1" {ball}/></body></worldbody></mujoco>"""
    mjm = mujoco.MjModel.from_xml_string(xml)
    m, d, (x,) = _load(mjm, [(mjm.qpos0.copy(), np.array([0.3, -0.2, -0.5, 1.0, 0.5, -2.0]), np.zeros(0),
                              np.zeros(mjm.nv))])
    wmimic.forward(m, d)
    mujoco.mj_forward(mjm, x)
    pairs, (_, _, _, slots) = _match(m, d, 0, x)
    assert x.ncon == 1
    slot = slots[pairs[0][1]]
    nrow = 1 if m.host["con_dim"][slot] == 1 else 2 * (m.host["con_dim"][slot] - 1)
    order = list(range(m.host["con_efcadr"][slot], m.host["con_efcadr"][slot] + nrow))
    assert nrow == x.nefc
    np.testing.assert_allclose(d.efc_J.numpy()[0][order], x.efc_J.reshape(x.nefc, mjm.nv), atol=1e-5)
    np.testing.assert_allclose(d.efc_D.numpy()[0][order], x.efc_D, rtol=1e-4)
    np.testing.assert_allclose(d.efc_aref.numpy()[0][order], x.efc_aref, rtol=1e-4, atol=1e-4)


def _divergence(mjm, states, nstep, eps=1e-6, seed=0):
    """MuJoCo's own largest qpos change after nstep steps when the initial qpos moves by eps."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for s in states:
        a, b = mujoco.MjData(mjm), mujoco.MjData(mjm)
        for x in (a, b):
            x.qpos[:], x.qvel[:], x.ctrl[:], x.qacc_warmstart[:] = s
        b.qpos[:] += rng.normal(size=mjm.nq) * eps
        for _ in range(nstep):
            mujoco.mj_step(mjm, a)
            mujoco.mj_step(mjm, b)
        worst = max(worst, float(np.abs(a.qpos - b.qpos).max()))
    return worst


@pytest.mark.parametrize("case", CASES)
def test_50_step_trajectory_with_contacts(case):
    """50 steps: within 1e-3 of MuJoCo in qpos, or within 100 times MuJoCo's own divergence after a 1e-6 change of
    the initial qpos where contact makes the motion chaotic. Controls held at the state's."""
    mjm, states = _states(case)
    m, d, mjds = _load(mjm, states)
    for _ in range(50):
        wmimic.step(m, d)
        for x in mjds:
            mujoco.mj_step(mjm, x)
    err = np.abs(d.qpos.numpy() - np.stack([x.qpos for x in mjds])).max()
    if err >= 1e-3:
        bound = 100 * _divergence(mjm, states, 50)
        assert err < bound, f"{case}: qpos error {err:.2e} after 50 steps, 100 x MuJoCo's divergence {bound:.2e}"


def _settle(mjm, m, steps, pd=True):
    d = wmimic.make_data(m, 1)
    x = mujoco.MjData(mjm)
    qpos = mjm.qpos0.copy()
    qpos[2] += 1.0
    x.qpos[:] = qpos
    d.qpos.assign(qpos[None])
    action = wp.zeros((1, m.nact), dtype=float, device=m.device)
    for _ in range(steps):
        if pd:
            wmimic.pd_control(m, d, action)
            x.ctrl[:] = reference_pd_ctrl(mjm, x.qpos, np.zeros(m.nact))
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
    return d, x


def test_dropped_humanoid_rests_at_mujoco_height():
    """Dropped from 1 m above its standing pose, without PD control (limp, limits on), for 3 s: the root comes to
    rest at MuJoCo's resting height within 1 cm."""
    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    m = wmimic.put_model(mjm, device=DEVICE)
    d, x = _settle(mjm, m, round(3.0 / mjm.opt.timestep), pd=False)
    ours, ref = float(d.qpos.numpy()[0, 2]), float(x.qpos[2])
    assert np.abs(d.qvel.numpy()[0]).max() < 0.5 and np.abs(x.qvel).max() < 0.5, "both should be at rest"
    assert abs(ours - ref) < 0.01, f"resting root height {ours:.4f} m, MuJoCo {ref:.4f} m"


@pytest.mark.parametrize("friction,sticks", [(1.0, True), (0.3, False)])
def test_box_on_tilted_gravity(friction, sticks):
    """Gravity tilted 30 degrees (a slope of tan 30 = 0.58): a resting box sticks with friction 1 and slides with
    0.3, as MuJoCo's does; after 1 s its position matches MuJoCo's to 1 mm."""
    xml = f"""<mujoco><option timestep="0.002" gravity="{9.81 * np.sin(np.pi / 6)} 0 {-9.81 * np.cos(np.pi / 6)}"/>
      <worldbody><geom type="plane" size="0 0 1" friction="{friction}"/>
      <body pos="0 0 0.0495"><freejoint/><geom type="box" size="0.1 0.1 0.05" friction="{friction}"/></body>
      </worldbody></mujoco>"""
    mjm = mujoco.MjModel.from_xml_string(xml)
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, 1)
    x = mujoco.MjData(mjm)
    for _ in range(500):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
    ours, ref = d.qpos.numpy()[0, :3], x.qpos[:3]
    assert (ref[0] < 0.01) == sticks, f"MuJoCo's box should {'stick' if sticks else 'slide'}: x = {ref[0]:.4f}"
    assert (ours[0] < 0.01) == sticks, f"wmimic's box should {'stick' if sticks else 'slide'}: x = {ours[0]:.4f}"
    np.testing.assert_allclose(ours, ref, atol=1e-3)


def test_contact_buffers_hold_every_possible_contact():
    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    m = wmimic.put_model(mjm, device=DEVICE)
    # 15 body geoms against the floor: 2 boxes (4 each), 8 capsules (2 each), 5 spheres
    assert m.nconmax == 2 * 4 + 8 * 2 + 5 == 29
    assert m.njmax == m.nlimit + 4 * m.nconmax
    assert m.nlimit == 2 * 4 + 8  # hinges (elbows, knees) have two sides, the 8 ball joints one cone


@pytest.mark.parametrize("xml,match", [
    ("""<worldbody><body><freejoint/><geom name="e" type="ellipsoid" size="0.1 0.1 0.2"/></body><body pos="1 0 0">
        <freejoint/><geom name="s" size="0.1"/></body></worldbody>""",
     r"geoms 'e' and 's' \(sphere and ellipsoid\) may collide"),
    ("""<worldbody><geom name="floor" type="plane" size="1 1 1"/><body><freejoint/><geom name="b" size="0.1"
        condim="4"/></body></worldbody>""", "condim 4 is not supported"),
    ("""<worldbody><body><freejoint/><geom name="a" type="capsule" size="0.1 0.1"/></body><body pos="1 0 0">
        <freejoint/><geom name="b" type="cylinder" size="0.1 0.1"/></body></worldbody>""",
     r"geoms 'a' and 'b' \(capsule and cylinder\) may collide"),
    ("""<option cone="elliptic"/><worldbody><geom type="plane" size="1 1 1"/><body><freejoint/>
        <geom size="0.1"/></body></worldbody>""", "pyramidal"),
])
def test_unsupported_contacts_are_named(xml, match):
    with pytest.raises(ValueError, match=match):
        wmimic.put_model(mujoco.MjModel.from_xml_string(f"<mujoco>{xml}</mujoco>"), device=DEVICE)


def test_capsule_box_is_refused_where_mujoco_changed_it(monkeypatch):
    """MuJoCo 4.1 changed its capsule-box collider; wmimic's is MuJoCo 4.0's, so with a later MuJoCo installed a
    capsule-box pair that may touch is refused by name, and other pairs still load."""
    import wmimic.collision_driver

    xml = """<mujoco><worldbody><geom name="floor" type="plane" size="1 1 1"/>
      <body><freejoint/><geom name="rod" type="capsule" size="0.05 0.2"/></body>
      <body pos="1 0 0"><freejoint/><geom name="crate" type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>"""
    mjm = mujoco.MjModel.from_xml_string(xml)
    monkeypatch.setattr(wmimic.collision_driver, "MUJOCO_VERSION", (4, 0))
    assert wmimic.put_model(mjm, device=DEVICE).npair == 3
    monkeypatch.setattr(wmimic.collision_driver, "MUJOCO_VERSION", (4, 2))
    with pytest.raises(ValueError, match=r"geoms 'rod' and 'crate' \(capsule and box\) may collide, but MuJoCo .*"
                                         r"capsule and box collider differs from MuJoCo 4.0's"):
        wmimic.put_model(mjm, device=DEVICE)
    mjm.geom_contype[mjm.geom("crate").id] = 0  # the crate touches the floor only
    mjm.geom_conaffinity[mjm.geom("crate").id] = 0
    mjm.geom_conaffinity[mjm.geom("floor").id] = 1
    mjm.geom_contype[mjm.geom("floor").id] = 1
    assert wmimic.put_model(mjm, device=DEVICE).npair >= 1


_BLOCKS_CHILD = """
import sys
import mujoco, numpy as np, warp as wp
import wmimic
wp.config.log_level = wp.LOG_WARNING
wp.config.enable_cpu_blocks = True
s = np.load(sys.argv[1])
m = wmimic.put_model(mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid")), device="cpu")
d = wmimic.make_data(m, len(s["qpos"]))
for f in ("qpos", "qvel", "ctrl", "qacc_warmstart"):
    getattr(d, f).assign(s[f])
for _ in range(10):
    wmimic.step(m, d)
np.savez(sys.argv[2], qpos=d.qpos.numpy(), qacc=d.qacc.numpy(), niter=d.solver_niter.numpy())
"""


@pytest.mark.slow
@pytest.mark.skipif(DEVICE != "cpu", reason="runs Warp's CPU device with several threads per block")
def test_block_kernels_with_many_threads(tmp_path):
    """The solver's block kernels (line search, gradient, warm-start choice, tiled Cholesky) with as many threads
    per world as on CUDA: Warp's CPU device runs them so with ``enable_cpu_blocks`` (in a child process, since
    the setting holds for the whole process). Ten steps from every humanoid state must give what one thread per
    world gives."""
    import subprocess
    import sys

    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    states = [s for case in CASES if case.startswith("humanoid/") for s in _states(case)[1]]
    fields = ("qpos", "qvel", "ctrl", "qacc_warmstart")
    np.savez(tmp_path / "in.npz", **{f: np.stack([s[k] for s in states]) for k, f in enumerate(fields)})
    subprocess.run([sys.executable, "-c", _BLOCKS_CHILD, str(tmp_path / "in.npz"), str(tmp_path / "out.npz")],
                   check=True, timeout=600)
    blocks = np.load(tmp_path / "out.npz")
    m, d, _ = _load(mjm, states)
    for _ in range(10):
        wmimic.step(m, d)
    np.testing.assert_array_equal(blocks["niter"], d.solver_niter.numpy())
    np.testing.assert_allclose(blocks["qpos"], d.qpos.numpy(), atol=1e-5)
    assert _rel(blocks["qacc"], d.qacc.numpy()) < 1e-4


@pytest.mark.parametrize("z1,h1,e1,z2,h2,e2", [
    (0.3, 0.2, "0 0 0", 0.38, 0.15, "0 0 0"),  # overlapping along the axis
    (0.3, 0.2, "0 0 0", 0.25, 0.05, "0 0 0"),  # one inside the other's span
    (0.3, 0.2, "0 0 0", 0.22, 0.15, "0 0 0"),
    (0.3, 0.2, "0 0 0", 0.38, 0.15, "3.14159265 0 0"),  # the second turned end for end
    (0.3, 0.2, "3.14159265 0 0", 0.38, 0.15, "0 0 0"),  # the first turned end for end
    (0.3, 0.05, "0 0 0", 0.3, 0.2, "0 0 0"),
    (0.3, 0.2, "0 0 0", 0.6, 0.15, "0 0 0"),  # overlapping over 5 cm
    (0.3, 0.2, "0 0 0", 0.62, 0.1, "0 0 0"),  # end to end: the nearest ends, twice
    (0.3, 0.2, "0 0 0", 0.38, 0.15, "1e-6 0 0"),  # parallel to 1e-6 rad: MuJoCo's parallel branch too
    (0.3, 0.2, "0 0 0", 0.38, 0.15, "0.0035 0 0"),  # 0.2 degrees: the general branch in both
    (0.3, 0.2, "0 0 0", 0.38, 0.15, "0.3 0.2 0"),
])
def test_capsule_pairs_match_mujoco(z1, h1, e1, z2, h2, e2):
    """Two capsules 2 cm apart sideways, parallel or nearly (MuJoCo 4.0.1's parallel capsules make two contacts
    at the ends of their overlap), against MuJoCo's contacts."""
    xml = f"""<mujoco><compiler angle="radian"/><worldbody>
      <body pos="0 0 {z1}" euler="{e1}"><freejoint/><geom type="capsule" size="0.04 {h1}"/></body>
      <body pos="0 0.02 {z2}" euler="{e2}"><freejoint/><geom type="capsule" size="0.04 {h2}"/></body>
    </worldbody></mujoco>"""
    mjm, m, d, x = _rest_pair(xml)
    assert x.ncon >= 1
    _assert_contacts_match(m, d, 0, x)


@pytest.mark.parametrize("hub", ["0 0 1", "3 -2 1.5"], ids=["near_origin", "away"])
@pytest.mark.parametrize("filterparent", [True, False], ids=["siblings", "parent_child"])
def test_capsules_meeting_at_a_joint_match_mujoco(hub, filterparent):
    """Capsules whose segments meet at one point, as a character's limbs do at a shared joint: two sibling
    capsules from their parent's origin (their nearest points coincide), and, with filterparent disabled, the parent's
    capsule ending there too. MuJoCo takes such a contact's normal from the geoms' axes (their cross product), not
    from the rounding left between the two points; the hub is also placed 3.6 m from the origin, where float32
    rounds a position to about 2e-7."""
    flag = "" if filterparent else '<option><flag filterparent="disable"/></option>'
    xml = f"""<mujoco>{flag}<worldbody>
      <body pos="{hub}"><freejoint/><geom type="capsule" fromto="0 0 0.3 0 0 0" size="0.06"/>
        <body><joint type="hinge" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0.2 0.1 -0.3" size="0.05"/></body>
        <body><joint type="hinge" axis="1 0 0"/><geom type="capsule" fromto="0 0 0 -0.25 0 -0.2" size="0.04"/></body>
      </body></worldbody></mujoco>"""
    mjm, m, d, x = _rest_pair(xml)
    assert x.ncon == (1 if filterparent else 3)
    _assert_contacts_match(m, d, 0, x)


@pytest.mark.parametrize("local", [(0.03, 0.05, 0.02), (0.23, 0.02, 0.0), (0.22, 0.17, 0.11), (0.0, 0.0, 0.14)],
                         ids=["centre_inside", "near_face", "near_corner", "above"])
def test_sphere_box_matches_mujoco(local):
    """A sphere against a turned box, placed in the box's frame: the centre inside it (the nearest face), near a
    face, near a corner, and touching the top, against MuJoCo's contact."""
    quat = np.array([0.9, 0.2, 0.3, 0.25]) / np.linalg.norm([0.9, 0.2, 0.3, 0.25])
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    pos = np.array([0, 0, 1.0]) + rot.reshape(3, 3) @ np.array(local)
    xml = f"""<mujoco><worldbody>
      <body pos="0 0 1" quat="{' '.join(map(str, quat))}"><freejoint/><geom type="box" size="0.2 0.15 0.1"/></body>
      <body pos="{' '.join(map(str, pos))}"><freejoint/><geom type="sphere" size="0.05"/></body>
    </worldbody></mujoco>"""
    mjm, m, d, x = _rest_pair(xml)
    assert x.ncon == 1
    _assert_contacts_match(m, d, 0, x)


@pytest.mark.parametrize("quat,height", [("1 0 0 0", 0.09), ("0.966 0.259 0 0", 0.1), ("0.707 0 0.707 0", 0.04),
                                         ("0.9 0.1 0.4 0.2", 0.07), ("1 0 0 0", 0.2)],
                         ids=["upright", "tilted_30", "on_its_side", "turned", "above"])
def test_plane_cylinder_matches_mujoco(quat, height):
    """A cylinder (radius 0.05, half-height 0.1) on the floor upright, tilted, on its side, turned, and just off
    it, against MuJoCo's contacts (up to 4: the deepest rim point, the other cap's, two more on the near rim)."""
    xml = f"""<mujoco><worldbody><geom type="plane" size="0 0 1"/>
      <body pos="0 0 {height}" quat="{quat}"><freejoint/><geom type="cylinder" size="0.05 0.1"/></body>
    </worldbody></mujoco>"""
    mjm, m, d, x = _rest_pair(xml)
    assert m.nconmax == 4
    _assert_contacts_match(m, d, 0, x)
    if height < 0.2:
        assert x.ncon >= 1
        err = _rel(d.qacc.numpy()[0], x.qacc)
        assert err < QACC_RTOL, f"qacc relative error {err:.2e}"


def _drop_spinning(body: str, steps: int = 500):
    """``body`` (one free body) dropped on the floor with a spin, stepped by wmimic and MuJoCo side by side at
    2 ms: MuJoCo's final MjData and the largest qpos difference on the way."""
    xml = f"""<mujoco><option timestep="0.002"/><worldbody><geom type="plane" size="0 0 1"/>{body}</worldbody>
    </mujoco>"""
    mjm = mujoco.MjModel.from_xml_string(xml)
    x = mujoco.MjData(mjm)
    x.qvel[:] = [0.3, 0, 0, 2, 1, 0]
    m, d, (x,) = _load(mjm, [(x.qpos.copy(), x.qvel.copy(), np.zeros(0), np.zeros(mjm.nv))])
    worst = 0.0
    for _ in range(steps):
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
        worst = max(worst, float(np.abs(d.qpos.numpy()[0] - x.qpos).max()))
    return x, worst


def test_dropped_cylinder_follows_mujoco():
    """A spinning cylinder dropped on the floor, 1 s (it lands, rolls and rests on its side): qpos within 1e-4 of
    MuJoCo's all the way."""
    x, worst = _drop_spinning('<body pos="0 0 0.3" quat="0.9 0.1 0.4 0.2"><freejoint/><geom type="cylinder" '
                              'size="0.05 0.1"/></body>')
    assert x.ncon == 2 and abs(x.qpos[2] - 0.05) < 1e-3  # resting on its side
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


@pytest.mark.parametrize("quat,height", [("1 0 0 0", 0.29), ("0.9 0.3 0.2 0.1", 0.2), ("0.7071 0.7071 0 0", 0.19),
                                         ("0.5 0.5 0.5 0.5", 0.09), ("1 0 0 0", 0.31)])
def test_plane_ellipsoid_matches_mujoco(quat, height):
    """An ellipsoid (semi-axes 0.1, 0.2, 0.3) on the floor in five poses, one just off it: one contact at its deepest
    point, as MuJoCo's; the qacc of a touching one as MuJoCo's."""
    xml = f"""<mujoco><worldbody><geom type="plane" size="0 0 1"/>
      <body pos="0 0 {height}" quat="{quat}"><freejoint/><geom type="ellipsoid" size="0.1 0.2 0.3"/></body>
    </worldbody></mujoco>"""
    mjm, m, d, x = _rest_pair(xml)
    assert m.nconmax == 1
    _assert_contacts_match(m, d, 0, x)
    assert x.ncon == (0 if height > 0.3 else 1)
    if x.ncon:
        err = _rel(d.qacc.numpy()[0], x.qacc)
        assert err < QACC_RTOL, f"qacc relative error {err:.2e}"


def test_dropped_ellipsoid_follows_mujoco():
    """A spinning ellipsoid dropped on the floor, 1 s (it lands, rolls and rocks on it): qpos
    within 1e-4 of MuJoCo's all the way."""
    x, worst = _drop_spinning('<body pos="0 0 0.4" quat="0.9 0.1 0.4 0.2"><freejoint/><geom type="ellipsoid" '
                              'size="0.05 0.1 0.2"/></body>')
    assert x.ncon == 1 and x.qpos[2] < 0.2  # on the floor, lower than when standing on its long axis
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


def _two_geoms(t1, s1, p1, e1, t2, s2, p2, e2, extra=""):
    return f"""<mujoco><compiler angle="radian"/><option gravity="0 0 0"/><worldbody>
      <body pos="{p1}" euler="{e1}"><freejoint/><geom type="{t1}" size="{s1}" {extra}/></body>
      <body pos="{p2}" euler="{e2}"><freejoint/><geom type="{t2}" size="{s2}" {extra}/></body>
    </worldbody></mujoco>"""


BOX = "0.3 0.2 0.1"
CAPSULE_BOX = {  # capsule (radius 0.05, half-length 0.2) pose against a box of half-sizes BOX at the origin, turned
    "lying_along_x": ("0 0 0.148", "0 1.570796 0", "0 0 0", 2),
    "lying_turned": ("0.05 0 0.148", "0 1.570796 0.5", "0 0 0.2", 2),
    "overhanging": ("0.3 0 0.148", "0 1.570796 0.3", "0 0 0", 2),
    "upright": ("0.1 0.05 0.348", "0.1 0 0", "0 0 0", 1),
    "tilted_on_top": ("0.1 0.05 0.2", "0.3 1.2 0", "0 0 0", 1),
    "across_an_edge": ("0.3 0 0.14", "1.570796 0 0", "0 0 0.3", 2),
    "across_an_edge_tilted": ("0.3 0.02 0.13", "1.4 0.3 0", "0 0.1 0.3", 1),
    "along_an_edge": ("0.33 0 0.13", "0 1.4 0", "0 0 0.1", 1),
    "beside": ("0.345 0 0", "0.2 0 0", "0 0 0.1", 2),
    "near_a_corner": ("0.33 0.22 0.13", "0.5 0.6 0", "0 0 0", 1),
}


@pytest.mark.parametrize("case", list(CAPSULE_BOX))
def test_capsule_box_matches_mujoco(case):
    """A capsule against a box lying on, over the edge of, upright on, across, along and beside it, against MuJoCo
    4.0.1's contacts (one, or two where the capsule lies along a face or crosses an edge)."""
    pos, euler, box_euler, ncon = CAPSULE_BOX[case]
    mjm, m, d, x = _rest_pair(_two_geoms("capsule", "0.05 0.2", pos, euler, "box", BOX, "0 0 0", box_euler))
    assert m.nconmax == 2 and x.ncon == ncon
    _assert_contacts_match(m, d, 0, x)


BOX_BOX = {  # box 2 (half-sizes, position, orientation) against box 1 of half-sizes BOX at the origin, turned
    "on_top_turned": ("0.2 0.15 0.1", "0.05 0.02 0.195", "0 0 0.3", "0 0 0", 5),
    "octagon": ("0.3 0.3 0.1", "0 0 0.199", "0 0 0.785398", "0 0 0", 8),
    "on_top_tilted": ("0.2 0.15 0.1", "0.05 0.02 0.199", "1e-3 2e-3 0.3", "0 0 0", 5),
    "overhanging": ("0.2 0.15 0.1", "0.35 0.1 0.198", "0 0.02 0.5", "0 0 0", 2),
    "on_an_edge": ("0.1 0.1 0.1", "0 0 0.238", "0.785398 0 0.2", "0 0 0", 1),
    "edges_crossed": ("0.1 0.3 0.1", "0 0 0.28", "0 0.785398 0", "0.785398 0 0", 1),
    "edges_skew": ("0.1 0.3 0.1", "0.02 0.01 0.28", "0.1 0.8 0.3", "0.7 0.1 0", 1),
    "beside": ("0.1 0.1 0.1", "0.395 0.05 0", "0 0 0.1", "0 0 0", 2),
}


@pytest.mark.parametrize("case", list(BOX_BOX))
def test_box_box_matches_mujoco(case):
    """Two boxes face on face (turned, tilted, overhanging, and turned 45 degrees so that the clipped face is an
    octagon: 8 contacts, the pair's every slot), edge on face, edge across edge, and side by side, against MuJoCo
    4.0.1's contacts."""
    size, pos, euler, box_euler, ncon = BOX_BOX[case]
    mjm, m, d, x = _rest_pair(_two_geoms("box", BOX, "0 0 0", box_euler, "box", size, pos, euler))
    assert m.nconmax == 8 and x.ncon == ncon
    _assert_contacts_match(m, d, 0, x)


@pytest.mark.parametrize("kind", ["capsule", "box"])
def test_box_pairs_at_random_match_mujoco(kind):
    """300 random placements of a capsule or a box against a box (random orientations, centres 0.3 m apart on
    each axis at one sigma): the same contacts as MuJoCo's in every world, within CONTACT_ATOL where the contacts
    are well conditioned (a capsule's sphere whose centre is within 20% of its radius of the box's surface has a
    normal that float32 resolves only to about 1e-4)."""
    size1 = "0.1 0.3" if kind == "capsule" else "0.2 0.3 0.15"
    mjm = mujoco.MjModel.from_xml_string(_two_geoms(kind, size1, "0 0 0", "0 0 0", "box", "0.3 0.2 0.15",
                                                    "1 0 0", "0 0 0"))
    rng = np.random.default_rng(21)
    states = []
    for _ in range(300):
        qpos = np.zeros(mjm.nq)
        qpos[3:7] = rng.normal(size=4)
        qpos[7:10] = rng.normal(size=3) * 0.3
        qpos[10:14] = rng.normal(size=4)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        qpos[10:14] /= np.linalg.norm(qpos[10:14])
        states.append((qpos, np.zeros(mjm.nv), np.zeros(0), np.zeros(mjm.nv)))
    m, d, xs = _load(mjm, states)
    wmimic.forward(m, d)
    counts = []
    for w, x in enumerate(xs):
        mujoco.mj_forward(mjm, x)
        counts.append(x.ncon)
        if kind == "capsule" and any(c.dist < -0.8 * 0.1 for c in x.contact[:x.ncon]):
            _match(m, d, w, x)  # the same set; positions compared only where well conditioned
        else:
            _assert_contacts_match(m, d, w, x)
    counts = np.bincount(counts)
    assert counts[1] > 20 and counts[2:].sum() > 20, f"worlds by contact count: {counts}"


def test_geom_margins_and_gaps_add():
    """MuJoCo 4.0 adds the two geoms' margins (and gaps): spheres 4.5 cm apart with margins 3 and 2 cm touch
    (5 cm), though neither margin alone reaches; with margins 3 and 0 and gaps 0 and 1 cm they do not (4 cm)."""
    body = '<body pos="0 0 {z}"><freejoint/><geom size="0.05" margin="{m}" gap="{g}"/></body>'
    for (m1, g1), (m2, g2), ncon in [((0.03, 0.01), (0.02, 0.005), 1), ((0.03, 0.0), (0.0, 0.01), 0)]:
        xml = (f'<mujoco><option gravity="0 0 -1"/><worldbody>{body.format(z=0.3, m=m1, g=g1)}'
               f'{body.format(z=0.445, m=m2, g=g2)}</worldbody></mujoco>')
        mjm, m, d, x = _rest_pair(xml)
        assert x.ncon == ncon
        _assert_contacts_match(m, d, 0, x)
        if ncon:
            assert x.contact[0].includemargin == pytest.approx(m1 + m2)
            err = _rel(d.qacc.numpy()[0], x.qacc)
            assert err < QACC_RTOL, f"qacc relative error {err:.2e}"


def test_box_dropped_on_a_box_follows_mujoco():
    """A spinning box dropped onto a box lying on the floor, 1 s (it lands and comes to rest on top): qpos within 1e-4
    of MuJoCo's all the way."""
    x, worst = _drop_spinning('<geom type="box" size="0.3 0.25 0.05" pos="0 0 0.05"/><body pos="0 0 0.35" '
                              'quat="0.9 0.1 0.4 0.2"><freejoint/><geom type="box" size="0.1 0.08 0.06"/></body>')
    assert x.ncon >= 4 and abs(x.qpos[2] - 0.1 - 0.06) < 0.05  # resting on the lower box
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


def test_capsule_dropped_on_a_box_follows_mujoco():
    """A spinning capsule dropped onto a box lying on the floor, 1 s: qpos within 1e-4 of MuJoCo's all the way."""
    x, worst = _drop_spinning('<geom type="box" size="0.3 0.25 0.05" pos="0 0 0.05"/><body pos="0 0 0.35" '
                              'quat="0.9 0.1 0.4 0.2"><freejoint/><geom type="capsule" size="0.04 0.12"/></body>')
    assert x.ncon >= 1 and x.qpos[2] < 0.2  # on the lower box
    assert worst < 1e-4, f"qpos {worst:.2e} from MuJoCo's"


def test_readme_lists_the_collision_table():
    """The README's list of supported geom pairs is the one the collision table writes."""
    from wmimic.kernels.collision import supported_pairs

    readme = (TESTS.parent / "README.md").read_text()
    assert f"    {supported_pairs()}\n" in readme
