"""Lumped MDOF model assembled from an element list (thesis Eq. 2.1-2.2).

Each element e carries a value v_e (mass kg, stiffness N/m, damping N s/m; for rotational systems
kg m^2, N m/rad, N m s/rad) and an incidence vector w_e: the unit vector of its DOF for a mass or an
element to ground, e_a - e_b for an element between DOFs a and b. Then

    M = sum_masses v_e w_e w_e^T,   K = sum_springs v_e w_e w_e^T,   C = sum_dampers v_e w_e w_e^T,

which for the system of Fig. 2.1 gives exactly Eq. (2.2). The dynamic stiffness is
Z(w) = K - w^2 M + i w C = W diag(z_e(w)) W^T with z_e = v_e * (1 | i w | -w^2).
All functions accept a batch of parameter vectors ``values`` of shape (..., n_elements).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import InputError

Kind = Literal["mass", "spring", "damper"]
KINDS: tuple[str, ...] = ("mass", "spring", "damper")


@dataclass(frozen=True)
class Element:
    """One lumped element. ``dofs`` holds one DOF name (mass, or element to ground) or two."""

    name: str
    kind: Kind
    dofs: tuple[str, ...]
    value: float


class LumpedModel:
    """Linear lumped system M x'' + C x' + K x = f (Eq. 2.1) built from elements."""

    def __init__(self, dofs: list[str] | tuple[str, ...], elements: list[Element] | tuple[Element, ...],
                 ground: str = "ground", field: str = "model"):
        self.dofs = tuple(dofs)
        self.elements = tuple(elements)
        self.ground = ground
        if not self.dofs:
            raise InputError(f"{field}.dofs", "at least one DOF is required")
        if len(set(self.dofs)) != len(self.dofs):
            raise InputError(f"{field}.dofs", "DOF names must be unique")
        if ground in self.dofs:
            raise InputError(f"{field}.dofs", f"'{ground}' is reserved for the ground")
        if not self.elements:
            raise InputError(f"{field}.elements", "at least one element is required")
        index = {d: i for i, d in enumerate(self.dofs)}
        n, ne = len(self.dofs), len(self.elements)
        W = np.zeros((n, ne))
        names = set()
        for e, el in enumerate(self.elements):
            f = f"{field}.elements[{e}]"
            if el.name in names:
                raise InputError(f"{f}.name", f"element name '{el.name}' is used twice")
            names.add(el.name)
            if el.kind not in KINDS:
                raise InputError(f"{f}.kind", f"expected one of {KINDS}, got '{el.kind}'")
            if not np.isfinite(el.value):
                raise InputError(f"{f}.value", "must be a finite number")
            if el.kind == "mass":
                if el.value <= 0:
                    raise InputError(f"{f}.value", f"mass must be > 0 kg, got {el.value}")
                if len(el.dofs) != 1:
                    raise InputError(f"{f}.dofs", "a mass sits on exactly one DOF")
            elif el.value < 0:
                raise InputError(f"{f}.value", f"{el.kind} must be >= 0, got {el.value}")
            if len(el.dofs) not in (1, 2):
                raise InputError(f"{f}.dofs", "expected one DOF (to ground) or two DOFs")
            if len(el.dofs) == 2 and el.dofs[0] == el.dofs[1]:
                raise InputError(f"{f}.dofs", "an element cannot connect a DOF to itself")
            for sign, d in zip((1.0, -1.0), el.dofs):
                if d == ground:
                    continue
                if d not in index:
                    raise InputError(f"{f}.dofs", f"DOF '{d}' does not exist (known: {', '.join(self.dofs)})")
                W[index[d], e] = sign
            if el.kind == "mass" and el.dofs[0] == ground:
                raise InputError(f"{f}.dofs", "a mass cannot sit on the ground")
        self.W = W
        self.kinds = np.array([el.kind for el in self.elements])
        self.values = np.array([el.value for el in self.elements], dtype=float)
        self.masks = {k: (self.kinds == k) for k in KINDS}
        self._check_regular(field)

    # ---------------------------------------------------------------- structure
    @property
    def n(self) -> int:
        return len(self.dofs)

    def dof_index(self, name: str, field: str) -> int:
        if name not in self.dofs:
            raise InputError(field, f"DOF '{name}' does not exist (known: {', '.join(self.dofs)})")
        return self.dofs.index(name)

    def _check_regular(self, field: str) -> None:
        M, C, K = self.matrices()
        nomass = [d for d, m in zip(self.dofs, np.diag(M)) if m <= 0]
        if nomass:
            raise InputError(f"{field}.elements", f"DOF(s) {', '.join(nomass)} carry no mass: M is singular")
        # K singular <=> some connected set of DOFs has no spring path to ground (rigid-body mode)
        if np.linalg.matrix_rank(K, tol=1e-12 * max(1.0, np.abs(K).max())) < self.n:
            raise InputError(f"{field}.elements", "the system is singular: K has a rigid-body mode "
                             "(some DOFs have no spring path to ground)")

    # ---------------------------------------------------------------- matrices
    def _assemble(self, values: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """W diag(values*weights) W^T for a batch of parameter vectors (..., ne) -> (..., n, n)."""
        return np.einsum("ie,...e,je->...ij", self.W, values * weights, self.W, optimize=True)

    def matrices(self, values: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mass, damping and stiffness matrices (Eq. 2.2), batched over leading axes of ``values``."""
        v = self.values if values is None else np.asarray(values, dtype=float)
        M, C, K = (self._assemble(v, self.masks[k].astype(float)) for k in ("mass", "damper", "spring"))
        return M, C, K

    def element_coefficients(self, omega: np.ndarray) -> np.ndarray:
        """z_e(w) / v_e: 1 for springs, i w for dampers, -w^2 for masses; shape (F, ne)."""
        w = np.asarray(omega, dtype=float)[:, None]
        return np.where(self.masks["spring"], 1.0 + 0j,
                        np.where(self.masks["damper"], 1j * w, -(w ** 2) + 0j))

    def dynamic_stiffness(self, omega: np.ndarray, values: np.ndarray | None = None) -> np.ndarray:
        """Z(w) = K - w^2 M + i w C, shape (..., F, n, n) for values of shape (..., ne)."""
        v = self.values if values is None else np.asarray(values, dtype=float)
        z = v[..., None, :] * self.element_coefficients(omega)
        return np.einsum("ie,...fe,je->...fij", self.W, z, self.W, optimize=True)

    def with_values(self, values: np.ndarray) -> "LumpedModel":
        els = [Element(el.name, el.kind, el.dofs, float(v)) for el, v in zip(self.elements, values)]
        return LumpedModel(self.dofs, els, self.ground)

    def is_proportionally_damped(self, rtol: float = 1e-9) -> bool:
        """Caughey condition C M^-1 K = K M^-1 C, i.e. real modes diagonalise C (needed by Eq. 2.3)."""
        M, C, K = self.matrices()
        P = C @ np.linalg.solve(M, K)
        Q = K @ np.linalg.solve(M, C)
        return bool(np.allclose(P, Q, rtol=rtol, atol=rtol * np.abs(P).max()))


def chain(n: int, mass: float = 1.0, stiffness: float = 1.0e4, damping: float = 10.0) -> LumpedModel:
    """An n-DOF chain grounded at both ends: ground-k-m1-k-m2-...-mn-k-ground, dampers beside springs."""
    dofs = [f"x{i + 1}" for i in range(n)]
    els: list[Element] = [Element(f"m{i + 1}", "mass", (d,), mass) for i, d in enumerate(dofs)]
    ends = ["ground"] + dofs + ["ground"]
    for i in range(n + 1):
        pair = tuple(x for x in (ends[i], ends[i + 1]) if x != "ground") if i in (0, n) else (ends[i], ends[i + 1])
        els.append(Element(f"k{i + 1}", "spring", pair, stiffness))
        els.append(Element(f"c{i + 1}", "damper", pair, damping))
    return LumpedModel(dofs, els)
