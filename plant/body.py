"""The rigid base on the floor: pose (x, y, θ) in the world, velocities (u, v, ω) in the body.

Reference §7, no slip, ideal rollers:

    M_t u̇ = Σ F_i cos β_i + m ω v − F_fu        M_t = m + (3/2) J_eq / R²
    M_t v̇ = Σ F_i sin β_i − m ω u − F_fv        J_t = J + 3 l² J_eq / R²
    J_t ω̇ = l Σ F_i − T_f                       J_eq = N² (J_rotor + J_gear) + J_wheel
    Ẋ = u cos θ − v sin θ,  Ẏ = u sin θ + v cos θ,  θ̇ = ω

F_i is the rim force τ_wi / R of wheel i. The wheel and rotor inertias enter as the
constants of M_t and J_t because Σ d_i d_iᵀ = (3/2) I and Σ d_i = 0 at 120°.

Integration (docs/plant.md): the velocity equations are written q̇ = N(q) − λ q with
the linear part λ = the back-EMF damping of the three drives plus viscous floor
friction (diagonal in (u, v, ω) for 120° wheels) plus the Coriolis turn of (u, v),
and N(q) the rest (drive inputs, Coulomb terms, current limit, gear direction).
The linear part is integrated exactly, N by the second-order exponential Runge–Kutta
scheme ETD2RK (Cox & Matthews 2002): exponential Euler as predictor, then N varying
linearly over the step. The drive time constants therefore do not limit the step.
"""

from __future__ import annotations

import cmath
import math


def reflected_inertia(ratio: float, rotor: float, gear: float, wheel: float) -> float:
    """J_eq = N²(J_rotor + J_gear) + J_wheel, the inertia one wheel adds (kg m², wheel side)."""
    return ratio * ratio * (rotor + gear) + wheel


def translational_mass(mass: float, j_eq: float, radius: float) -> float:
    """M_t = m + (3/2) J_eq / R² (reference §7)."""
    return mass + 1.5 * j_eq / (radius * radius)


def yaw_inertia_total(yaw: float, j_eq: float, radius: float, l: float) -> float:
    """J_t = J + 3 l² J_eq / R² (reference §7)."""
    return yaw + 3.0 * l * l * j_eq / (radius * radius)


Coefficients = tuple  # (decay, gain, ramp, tail) of phi_coefficients


def phi_coefficients(lam, h: float):
    """For the rate λ (real or complex) and step h, with x = λh:

    decay = e^{−x},  gain = ∫₀ʰ e^{−λt} dt = (1 − e^{−x})/λ,
    ramp = (h − gain)/λ  (response to a unit constant forcing, integrated form),
    tail = (h²/2 − ramp)/(λ h)  (∫ of the response to a unit forcing ramp t/h).
    Series near x = 0 keep them accurate when λ is tiny.
    """
    x = lam * h
    if abs(x) < 1e-4:
        return (1.0 - x + 0.5 * x * x, h * (1.0 - x / 2.0 + x * x / 6.0),
                h * h * (0.5 - x / 6.0 + x * x / 24.0), h * h * (1.0 / 6.0 - x / 24.0 + x * x / 120.0))
    decay = cmath.exp(-x) if isinstance(lam, complex) else math.exp(-x)
    gain = (1.0 - decay) / lam
    ramp = (h - gain) / lam
    return decay, gain, ramp, (0.5 * h * h - ramp) / x


class RigidBody:
    """State and step of the base. Forces come from the caller's force function."""

    def __init__(self, mass: float, m_t: float, j_t: float, a_trans: float, a_rot: float):
        self.mass, self.m_t, self.j_t = mass, m_t, j_t
        self.a_trans, self.a_rot = a_trans, a_rot    # 1/s: linear damping over inertia
        self.x = self.y = self.theta = 0.0
        self.u = self.v = self.omega = 0.0
        self._cache: dict[int, Coefficients] = {}

    def yaw_coefficients(self, h_ns: int) -> Coefficients:
        """The yaw step's coefficients for a step of h_ns (cached for the usual steps)."""
        co = self._cache.get(h_ns)
        if co is None:
            co = phi_coefficients(self.a_rot, h_ns * 1e-9)
            if len(self._cache) < 64:
                self._cache[h_ns] = co
        return co

    def accelerations(self, fu: float, fv: float, tw: float) -> tuple[float, float, float]:
        """(u̇, v̇, ω̇) for the applied forces (N, N, N m), Coriolis m ω v, −m ω u added."""
        mw = self.mass * self.omega
        return ((fu + mw * self.v) / self.m_t, (fv - mw * self.u) / self.m_t, tw / self.j_t)

    def step(self, h_ns: int, forces) -> tuple[float, float, float, tuple[float, float, float]]:
        """Advance by h; ``forces(u, v, ω)`` gives the applied (F_u, F_v, T) with inputs held.

        Translation as one complex velocity z = u + i v: ż = N − λ z, λ = a + i m ω₀/M_t.
        ETD2RK: z_p = z e^{−λh} + N₀ gain;  z(h) = z_p + (N(z_p) − N₀) ramp/h.
        Rotation likewise with the real rate a_rot. The pose uses the ∫u, ∫v, ∫ω of the
        same scheme and the heading at mid-step. Returns ∫u dt, ∫v dt, Δθ and the forces
        at the start of the step.
        """
        h = h_ns * 1e-9
        m_t, j_t, a, ar = self.m_t, self.j_t, self.a_trans, self.a_rot
        kappa = self.mass / m_t
        z0, w0 = complex(self.u, self.v), self.omega
        lam = complex(a, kappa * w0)
        e, g, r, q = phi_coefficients(lam, h)
        er, gr, rr, qr = self.yaw_coefficients(h_ns)
        f0 = forces(z0.real, z0.imag, w0)
        n0 = complex(f0[0], f0[1]) / m_t + a * z0
        nw0 = f0[2] / j_t + ar * w0
        zp = z0 * e + n0 * g                       # predictor: exponential Euler
        wp = w0 * er + nw0 * gr
        f1 = forces(zp.real, zp.imag, wp)
        dn = complex(f1[0], f1[1]) / m_t + a * zp - 1j * kappa * (wp - w0) * zp - n0
        dnw = f1[2] / j_t + ar * wp - nw0
        z1 = zp + dn * (r / h)
        sz = z0 * g + n0 * r + dn * q
        dth = w0 * gr + nw0 * rr + dnw * qr
        self.u, self.v = z1.real, z1.imag
        self.omega = wp + dnw * (rr / h)
        su, sv = sz.real, sz.imag
        mid = self.theta + 0.5 * dth
        c, s = math.cos(mid), math.sin(mid)
        self.x += c * su - s * sv
        self.y += s * su + c * sv
        self.theta += dth
        return su, sv, dth, f0
