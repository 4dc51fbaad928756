"""Host functions for the smooth stages, named as MuJoCo's (engine_core_smooth): each launches its kernel."""

from __future__ import annotations

import warp as wp

from wmimic.kernels import kinematics as _k
from wmimic.types import Data, Model


def kinematics(m: Model, d: Data):
    """As mj_kinematics: fills ``xpos``, ``xquat``, ``xmat``, ``xipos``, ``ximat``, ``xanchor``, ``xaxis``,
    ``geom_xpos`` and ``geom_xmat`` from ``qpos``; one launch per tree level, then the geoms."""
    for start, count in m.body_levels:
        wp.launch(
            _k.kinematics,
            dim=(d.nworld, count),
            inputs=[
                start, m.body_level, m.qpos0, m.body_parentid, m.body_jntadr, m.body_jntnum, m.body_pos,
                m.body_quat, m.body_ipos, m.body_iquat, m.jnt_type, m.jnt_qposadr, m.jnt_pos, m.jnt_axis, d.qpos,
            ],
            outputs=[d.xpos, d.xquat, d.xmat, d.xipos, d.ximat, d.xanchor, d.xaxis],
            device=m.device,
        )
    if m.ngeom:
        wp.launch(_k.geom_pose, dim=(d.nworld, m.ngeom), inputs=[m.geom_bodyid, m.geom_pos, m.geom_quat, d.xpos,
                                                                  d.xquat],
                  outputs=[d.geom_xpos, d.geom_xmat], device=m.device)


def com_pos(m: Model, d: Data):
    """As mj_comPos: fills ``subtree_com``, ``cinert`` and ``cdof``; needs :func:`kinematics` first."""
    d.subtree_com.zero_()
    wp.launch(_k.subtree_com, dim=(d.nworld, m.nbody),
              inputs=[m.body_treeend, m.body_mass, m.body_subtreemass, d.xipos], outputs=[d.subtree_com],
              device=m.device)
    wp.launch(
        _k.com_pos,
        dim=(d.nworld, m.nbody),
        inputs=[
            m.body_rootid, m.body_jntadr, m.body_jntnum, m.body_mass, m.body_inertia, m.jnt_type, m.jnt_dofadr,
            d.xmat, d.xipos, d.ximat, d.xanchor, d.xaxis, d.subtree_com,
        ],
        outputs=[d.cinert, d.cdof],
        device=m.device,
    )


def com_vel(m: Model, d: Data):
    """As mj_comVel: fills ``cvel`` and ``cdof_dot`` from ``qvel``; needs :func:`com_pos` first. One launch per
    tree level."""
    for start, count in m.body_levels:
        wp.launch(
            _k.com_vel,
            dim=(d.nworld, count),
            inputs=[start, m.body_level, m.body_parentid, m.body_jntadr, m.body_jntnum, m.jnt_type, m.jnt_dofadr,
                    d.qvel, d.cdof],
            outputs=[d.cvel, d.cdof_dot],
            device=m.device,
        )
