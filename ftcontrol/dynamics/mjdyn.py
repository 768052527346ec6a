"""MuJoCo's own view of the dynamics at a given state, for the cross-checks.

Shapes: q, v, a are (nv,); M is (nv, nv).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ftcontrol.errors import state_vector


class MujocoDynamics:
    """M, bias and inverse dynamics from a compiled MuJoCo model at arbitrary states.

    Works on a private copy of the model whose constraints (joint limits, friction loss,
    equalities) are disabled, so that ``inverse`` returns M a + C v + G + B v exactly: the
    rigid-body part, armature and joint damping, nothing the constraint solver adds.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model.__copy__()
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        self.data = mujoco.MjData(self.model)
        self.n = self.model.nv

    def _set(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        self.data.qpos[:] = state_vector("q", q, self.n)
        if v is None:
            self.data.qvel[:] = 0.0
        else:
            self.data.qvel[:] = state_vector("v", v, self.n)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg·m²] from ``mj_fullM``, armature included, shape (nv, nv)."""
        self._set(q)
        mujoco.mj_fwdPosition(self.model, self.data)
        out = np.zeros((self.n, self.n))
        mujoco.mj_fullM(self.model, self.data, out)
        return out

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``qfrc_bias`` = C(q, v) v + G(q) [N·m], shape (nv,)."""
        self._set(q, v)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``mj_inverse``: the joint torque that gives acceleration a [N·m], shape (nv,)."""
        self._set(q, v)
        self.data.qacc[:] = state_vector("a", a, self.n)
        mujoco.mj_inverse(self.model, self.data)
        return self.data.qfrc_inverse.copy()
