"""Segmentation terms of the z-step: Mumford–Shah boundary length, partition of unity, area.

All terms act on the indicator variables ``z`` (one row per segment, on the full shape ``Y``)
with ``η(z) = ½ (tanh z + 1)`` and are scale-invariant by construction (normalised by
``area(Y)`` or ``sqrt(area(Y))`` inside), so one set of weights works in normalised and in TOSCA
units.

Mumford–Shah (docs/method-notes.md, "Mumford–Shah term")
--------------------------------------------------------
PFM/NRP apply the discrete MS functional to the raw variable ``v`` with
``η = ½ tanh(6(v - ½)) + ½``. SPFC's variable is ``z = 6(v - ½)``, so we evaluate
``MS(z) = MS_PFM(v)`` at ``v = z/6 + ½``: per triangle ``T = (a, b, c)`` with
``e1 = x_b - x_a``, ``e2 = x_c - x_a``, ``E = e1·e1``, ``F = e1·e2``, ``G = e2·e2``,

.. math::

    D_T(v) = \\sqrt{G p^2 + E q^2 - 2 F p q}, \\quad p = v_b - v_a, \\; q = v_c - v_a,

(``D_T = 2 area_T |∇v|_T``), ``ξ(v) = exp(-(v - ½)^2 / (2σ^2))`` and
``MS = Σ_T (ξ_a + ξ_b + ξ_c)/6 · D_T / sqrt(area(Y))``. By the co-area formula, for ``v``
varying smoothly from 0 to 1 across a curve of length ``ℓ``,
``MS ≈ ℓ/sqrt(area(Y)) · ∫_0^1 ξ = ℓ/sqrt(area(Y)) · σ sqrt(2π) erf(1/(2σ√2))``
(``≈ 0.4951 ℓ`` for σ = 0.2). For a *sharp* indicator with ``v ∈ {0, 1}`` (``z = ±3``) the
transition band carries ``ξ(0) = exp(-1/(8σ^2))`` (``≈ 0.0439``) and, on a grid cut along grid
lines, ``Σ_T area_T |∇v|_T = ℓ`` exactly. Flat triangles are smoothed as
``sqrt(D_T^2 + (2 area_T δ)^2)`` with ``δ = ms_delta / sqrt(area(Y))`` (a tiny gradient
magnitude in units of 1/length; bias ≤ ``ms_delta`` on the normalised energy) so the energy is
C¹ everywhere (the reference code skips triangles with ``D_T ≤ 1e-10`` instead).

Partition of unity
------------------
``P(Z) = ½ Σ_v (s_v / area(Y)) (Σ_{i=0..m} η(z_i)_v - 1)^2``. The reference code (NRP) sums
over vertices unweighted (``½ Σ_v (…)^2``), which grows with the vertex count; the mass weights
make SPFC's term a mesh-independent, dimensionless L² norm (``≈ (1/n)·`` the reference term on a
uniform mesh, so reference weight ``w`` corresponds to about ``w·n`` here).

Area
----
``A_i(z_i) = ((area(X_i) - s_Yᵀ η(z_i)) / area(Y))^2`` for the parts ``i = 1..m`` (not for the
null segment 0). The reference code uses the unnormalised square (area units²).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from .errors import InputError
from .mesh import Shape
from .validation import CheckedConfig, Rule, real

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def _eta_and_deriv(Z: FloatArray) -> tuple[FloatArray, FloatArray]:
    th = np.tanh(Z)
    return 0.5 * (th + 1.0), 0.5 * (1.0 - th * th)


class MumfordShah:
    """Discrete Mumford–Shah boundary length of ``η(z)`` (PFM discretisation, z-units).

    Parameters
    ----------
    full : Shape
        The full shape ``Y``.
    sigma : float
        Width of the smoothed delta in PFM's ``v`` units (reference: 0.2, i.e. 1.2 in z).
    delta : float
        Smoothing of ``|∇v|`` (normalised units), see module notes.
    """

    def __init__(self, full: Shape, sigma: float = 0.2, delta: float = 1e-6):
        if not sigma > 0:
            raise InputError("sigma", f"must be > 0, got {sigma}")
        if not delta >= 0:
            raise InputError("delta", f"must be >= 0, got {delta}")
        self.n = full.n_vertices
        self._cloud = None
        if full.is_point_cloud:  # the same term on the robust Laplacian's weights
            from .pointcloud import PointCloudMumfordShah

            self._cloud = PointCloudMumfordShah(full, sigma, delta)
            return
        self.faces = np.asarray(full.faces, dtype=np.int64)
        x = full.vertices
        e1 = x[self.faces[:, 1]] - x[self.faces[:, 0]]
        e2 = x[self.faces[:, 2]] - x[self.faces[:, 0]]
        self.E = np.einsum("ij,ij->i", e1, e1)
        self.F = np.einsum("ij,ij->i", e1, e2)
        self.G = np.einsum("ij,ij->i", e2, e2)
        sqrt_area = float(np.sqrt(full.area))
        self.norm = 1.0 / sqrt_area
        self.eps2 = (2.0 * full.face_areas * delta / sqrt_area) ** 2
        self.sigma = float(sigma)

    def energy_and_grad(self, z: FloatArray) -> tuple[float, FloatArray]:
        """MS(z) and its gradient.

        Parameters
        ----------
        z : (n,) ndarray

        Returns
        -------
        energy : float
        grad : (n,) ndarray
        """
        if self._cloud is not None:
            return self._cloud.energy_and_grad(z)
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (self.n,):
            raise InputError("z", f"expected shape ({self.n},), got {z.shape}")
        v = z / 6.0 + 0.5
        f = self.faces
        va, vb, vc = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        p = vb - va
        q = vc - va
        D = np.sqrt(
            np.maximum(self.G * p * p + self.E * q * q - 2.0 * self.F * p * q, 0.0) + self.eps2
        )
        s2 = self.sigma**2
        dv = v - 0.5
        xi = np.exp(-(dv * dv) / (2.0 * s2))
        dxi = -dv / s2 * xi
        xi_sum = xi[f[:, 0]] + xi[f[:, 1]] + xi[f[:, 2]]
        energy = float(np.dot(xi_sum, D)) / 6.0
        # dD/dp, dD/dq (D > 0 whenever eps2 > 0; guard the delta = 0 case)
        inv_d = np.divide(1.0, D, out=np.zeros_like(D), where=D > 1e-300)
        dDp = (self.G * p - self.F * q) * inv_d
        dDq = (self.E * q - self.F * p) * inv_d
        w = xi_sum / 6.0
        n = self.n
        g = np.bincount(f[:, 1], weights=w * dDp, minlength=n)
        g += np.bincount(f[:, 2], weights=w * dDq, minlength=n)
        g -= np.bincount(f[:, 0], weights=w * (dDp + dDq), minlength=n)
        # ξ' part: Σ_{T∋k} D_T/6 ξ'(v_k)
        dsum = np.bincount(f.ravel(), weights=np.repeat(D, 3), minlength=n)
        g += dsum * dxi / 6.0
        # chain rule dv/dz = 1/6 and normalisation
        return energy * self.norm, g * (self.norm / 6.0)


@dataclass(frozen=True)
class SegmentationConfig(CheckedConfig):
    """Weights and parameters of :class:`SegmentationTerms`.

    The defaults are starting values in SPFC's dimensionless units, not tuned; reference
    weights do not transfer 1:1 (see the module notes for the conversions).

    Parameters
    ----------
    ms_weight : float
        Weight of the Mumford–Shah term (summed over all segments incl. null).
    partition_weight : float
        Weight of the partition-of-unity penalty.
    area_weight : float
        Weight of the area penalty (summed over parts 1..m).
    ms_sigma : float
        ξ width in PFM v-units (0.2).
    ms_delta : float
        Smoothing of flat triangles (normalised units).
    """

    ms_weight: float = 1.0
    partition_weight: float = 1e3
    area_weight: float = 1e2
    ms_sigma: float = 0.2
    ms_delta: float = 1e-6

    RULES: ClassVar[dict[str, Rule]] = {
        "ms_weight": real(0.0),
        "partition_weight": real(0.0),
        "area_weight": real(0.0),
        "ms_sigma": real(0.0, lo_open=True),
        "ms_delta": real(0.0),
    }


class SegmentationTerms:
    """Mumford–Shah + partition of unity + area terms for stacked indicators.

    Parameters
    ----------
    full : Shape
        Full shape ``Y`` (n vertices).
    part_areas : (m,) ndarray
        ``area(X_i)`` of the parts, in the units of ``full``.
    config : SegmentationConfig, optional
    """

    def __init__(self, full: Shape, part_areas: NDArray, config: SegmentationConfig | None = None):
        self.config = config or SegmentationConfig()
        a = np.atleast_1d(np.asarray(part_areas, dtype=np.float64))
        if a.ndim != 1 or a.size == 0 or np.any(~np.isfinite(a)) or np.any(a <= 0):
            raise InputError(
                "part_areas",
                f"expected (m,) positive finite areas, got shape {a.shape} values {a[:5].tolist()}",
            )
        self.part_areas = a
        self.m = a.size
        self.n = full.n_vertices
        self.area = float(full.area)
        self.mass = np.asarray(full.mass, dtype=np.float64)
        self.ms = MumfordShah(full, self.config.ms_sigma, self.config.ms_delta)

    def _check(self, Z: NDArray) -> FloatArray:
        Z = np.asarray(Z, dtype=np.float64)
        shape = (self.m + 1, self.n)
        if Z.shape != shape:
            raise InputError(
                "Z",
                f"expected shape {shape} (null + {self.m} parts × full vertices), got {Z.shape}",
            )
        return Z

    def partition(self, Z: FloatArray) -> tuple[float, FloatArray]:
        """Partition-of-unity penalty ``P`` and its gradient (m+1, n) for ``Z`` (m+1, n)."""
        Z = self._check(Z)
        eta, deta = _eta_and_deriv(Z)
        w = self.mass / self.area
        r = eta.sum(axis=0) - 1.0
        return 0.5 * float(np.dot(w, r * r)), (w * r)[None, :] * deta

    def area_terms(self, Z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Area penalties ``A_i`` (m,) of rows 1..m and their gradient (m+1, n) (row 0 zero)."""
        Z = self._check(Z)
        eta, deta = _eta_and_deriv(Z[1:])
        res = (self.part_areas - eta @ self.mass) / self.area
        grad = np.zeros_like(Z)
        grad[1:] = (-2.0 * res / self.area)[:, None] * self.mass[None, :] * deta
        return res * res, grad

    def energy_and_grad(self, Z: NDArray) -> tuple[float, FloatArray, dict[str, float]]:
        """Weighted sum of all terms.

        Parameters
        ----------
        Z : (m+1, n) ndarray
            Row 0 = null segment (MS and partition only), rows 1..m = parts.

        Returns
        -------
        energy : float
        grad : (m+1, n) ndarray
        terms : dict
            Unweighted values: ``"mumford_shah"`` (sum over rows), ``"partition"``, ``"area"``
            (sum over parts), and ``"mumford_shah_<i>"``, ``"area_<i>"`` per row.
        """
        cfg = self.config
        Z = self._check(Z)
        grad = np.zeros_like(Z)
        terms: dict[str, float] = {}
        ms_total = 0.0
        for i in range(self.m + 1):
            e, g = self.ms.energy_and_grad(Z[i])
            grad[i] += cfg.ms_weight * g
            terms[f"mumford_shah_{i}"] = e
            ms_total += e
        p, gp = self.partition(Z)
        a, ga = self.area_terms(Z)
        grad += cfg.partition_weight * gp + cfg.area_weight * ga
        for i in range(self.m):
            terms[f"area_{i + 1}"] = float(a[i])
        terms["mumford_shah"] = ms_total
        terms["partition"] = p
        terms["area"] = float(a.sum())
        energy = (
            cfg.ms_weight * ms_total + cfg.partition_weight * p + cfg.area_weight * terms["area"]
        )
        return float(energy), grad, terms
