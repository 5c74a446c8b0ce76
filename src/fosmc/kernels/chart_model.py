"""The nominal chart model (2.6) inverted and applied, for the model-based rival controllers.

On the chart χ = [y, Θ] the robot obeys (2.6), ``M̄(Θ) χ̈ + V̄(Θ, Θ̇) χ̇ + F̄ + τ̄_d = u`` with
(docs/design.md, "The model")::

    M̄ = diag(m / sin²Θ, I),    V̄ χ̇ = [−m Θ̇ cos Θ / sin³Θ · ẏ, 0],

plus, with the centre of mass a distance d ahead of the axle, the terms ``−m d Θ̇² / sin Θ``
in the first channel and ``+m d Θ̇ ẏ / sin Θ`` in the second. A controller that wants the
acceleration ``a`` of χ asks, with the nominal robot (friction and τ_d unknown to it), for::

    u = M̄₀(Θ) a + V̄₀(Θ, Θ̇) χ̇        (computed torque)

which is what :func:`inverse` returns; :func:`forward` is its inverse on the nominal plant,
``χ̈ = M̄₀⁻¹ (u − V̄₀ χ̇)``, the acceleration that u produces when the model is exact. The
arithmetic of :func:`inverse` is NTSMC's (:func:`fosmc.kernels.controllers.ntsmc_step`), so
the model-based controllers all speak the same nominal model.

References
----------
.. [1] Kumar & Chaudhary 2025, eq. (2.6).
.. [2] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall 1991, §9.1
   (computed torque).
"""

from __future__ import annotations

from fosmc.kernels._jit import njit

__all__ = ["inverse", "forward"]


@njit(inline="always")
def inverse(a0, a1, y_dot, theta_dot, sin_theta, cos_theta, m, inertia, md, has_offset):
    """u = M̄₀(Θ) a + V̄₀(Θ, Θ̇) χ̇ for the desired χ̈ = a = [a0, a1] (see the module docstring)."""
    inv_sin = 1.0 / sin_theta
    u0 = m * inv_sin * inv_sin * (a0 - theta_dot * cos_theta * inv_sin * y_dot)
    u1 = inertia * a1
    if has_offset:
        u0 -= md * theta_dot * inv_sin * theta_dot
        u1 += md * theta_dot * inv_sin * y_dot
    return u0, u1


@njit(inline="always")
def forward(u0, u1, y_dot, theta_dot, sin_theta, cos_theta, m, inertia, md, has_offset):
    """χ̈ = M̄₀⁻¹ (u − V̄₀ χ̇) on the nominal plant: the inverse of :func:`inverse`."""
    if has_offset:
        u0 += md * theta_dot * theta_dot / sin_theta
        u1 -= md * theta_dot * y_dot / sin_theta
    a0 = sin_theta * sin_theta * u0 / m + theta_dot * cos_theta / sin_theta * y_dot
    return a0, u1 / inertia
