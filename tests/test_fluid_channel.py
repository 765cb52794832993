#!/usr/bin/python3
"""Fluid alone: pressure-driven flow in the rigid 2D channel (interface held at no-slip).

1. Steady Poiseuille flow (one step of Δt = 1e8 s): P2–P1 reproduces u = G/(2μ)(R² − y²) and
   the linear pressure exactly (error at round-off level); with the outlet resistance effect
   (traction −R_o Q n, Q = ∫ u·n ds) the outlet pressure is R_o Q and the gradient falls to
   G' = G/(1 + R_o H³/(12 μ L)): the same exactness on 2 ranks, Q from the flux functional.
2. Start-up from rest under the constant gradient G: exact series solution
     u(y,t) = G/(2μ)(R² − y²) − Σ_n 2GR²(−1)^n/(μ α_n³) cos(α_n y/R) exp(−ν α_n² t/R²),
   α_n = (2n+1)π/2. Backward Euler in time: the error at t = T falls at rate 1 in Δt.
3. BDF2 (-time_scheme bdf2) on a start-up with the gradient ramped, G(t) = G(1 − exp(−t/τ)):
   each mode is then a_n(t) = λ_n ∫_0^t exp(−λ_n(t−s)) g(s) ds (Duhamel; closed form below), and
   the error falls at rate 2. (The ramp makes the solution's history through t = 0 smooth
   enough for the zero-history start; under the sudden gradient of 2. BDF2 from rest straddles
   the kink at t = 0 and is first order: docs/verification.md §2.)
Sections carry P (inlet) and 0 (outlet) with the transverse velocity held at 0.
"""
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, rate, read_fields, run

mu, rho, G, R, L = 1.0, 1.0, 8.0, 0.5, 1.0


def exact(y, t):
    u = G / (2 * mu) * (R**2 - y**2)
    for n in range(200):
        a = (2 * n + 1) * np.pi / 2
        u -= 2 * G * R**2 * (-1) ** n / (mu * a**3) * np.cos(a * y / R) * np.exp(-mu / rho * a**2 * t / R**2)
    return u


def exact_ramped(y, t, tau):
    """start-up under G(1 − exp(−t/τ)): Σ_n c_n cos(α_n y/R) λ_n ∫_0^t exp(−λ_n(t−s))(1 − exp(−s/τ)) ds"""
    u = np.zeros_like(y)
    for n in range(200):
        a = (2 * n + 1) * np.pi / 2
        lam, c = mu / rho * a**2 / R**2, 2 * G * R**2 * (-1) ** n / (mu * a**3)
        u += c * np.cos(a * y / R) * ((1 - np.exp(-lam * t)) - lam * (np.exp(-t / tau) - np.exp(-lam * t)) / (lam - 1 / tau))
    return u


def solve(dt, T, inlet=G * L, scheme="be", extra=()):
    out = outdir("channel")
    run(["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.05,
         "-mesh_geo_set", f"L={L}", "-mu", mu, "-rho_f", rho, "-convection", 0, "-dt", dt, "-T", T, "-time_scheme", scheme,
         "-bc_list", "inlet,outlet,interface,wall_ends", "-bc_interface_type", "noslip",
         "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0,
         "-bc_inlet_value", inlet, "-bc_inlet_fix_components", 1,
         "-bc_outlet_type", "pressure", "-bc_outlet_value", 0, "-bc_outlet_fix_components", 1,
         "-output_dir", out, *extra], ranks=2)
    f = read_fields(f"{out}/fields.h5")
    fluid = np.abs(f["X"][:, 1]) <= R + 1e-12
    LAST.update(f)
    return f["X"][fluid], f["velocity_vector"][fluid], f["pressure_scalar"][fluid]


LAST = {}  # the last run's vertex fields


X, U, p = solve(1e8, 1e8)  # one step: inertia rho R^2/(mu dt) ~ 1e-9
e_u = np.max(np.abs(U[:, 0] - G / (2 * mu) * (R**2 - X[:, 1] ** 2))) / (G * R**2 / (2 * mu))
e_p = np.max(np.abs(p - G * (L - X[:, 0]))) / (G * L)
print(f"steady Poiseuille: max rel. error u {e_u:.2e}, p {e_p:.2e}, max |u_y| {np.max(np.abs(U[:, 1])):.1e}")
check(e_u < 1e-8 and e_p < 1e-8, "steady Poiseuille reproduced to round-off (P2-P1 contains it)")
# the wall shear stress on the interface y = ±R: μ|∂u/∂y| = G R, along the flow, on both walls
on = np.abs(np.abs(LAST["X"][:, 1]) - R) < 1e-9
W = LAST["wall_shear_stress_vector"]
e_w = max(np.abs(W[on, 0] - G * R).max(), np.abs(W[on, 1]).max()) / (G * R)
print(f"steady Poiseuille: wall shear stress at {on.sum()} interface vertices, max rel. error {e_w:.2e} (G R = {G * R:g}); max off the interface {np.abs(W[~on]).max():.1e}")
check(on.sum() > 0 and e_w < 1e-8 and np.abs(W[~on]).max() == 0, "wall shear stress G R on both walls (P2 contains it), 0 off the interface")

R_o, H = 12.0, 2 * R  # halves the flow: R_o = 12 μ L / H³, the channel's own resistance
X, U, p = solve(1e8, 1e8, extra=["-effects", "outlet_resistance", "-outlet_resistance", R_o])
Gr = G / (1 + R_o * H**3 / (12 * mu * L))
p_out = R_o * Gr * H**3 / (12 * mu)
e_u = np.max(np.abs(U[:, 0] - Gr / (2 * mu) * (R**2 - X[:, 1] ** 2))) / (Gr * R**2 / (2 * mu))
e_p = np.max(np.abs(p - p_out - Gr * (L - X[:, 0]))) / (G * L)
print(f"steady Poiseuille with outlet resistance R = {R_o}: outlet pressure R Q = {p_out:.4f}, max rel. error u {e_u:.2e}, p {e_p:.2e}")
check(e_u < 1e-8 and e_p < 1e-8, "outlet resistance: steady Poiseuille at the reduced gradient, outlet pressure R Q, to round-off")

T, dts, errs = 0.05, [0.01, 0.005, 0.0025], []
for dt in dts:
    X, U, p = solve(dt, T)
    e = np.max(np.abs(U[:, 0] - exact(X[:, 1], T))) / np.max(exact(X[:, 1], T))
    print(f"start-up flow, dt = {dt}: max rel. error at t = {T}: {e:.3e}")
    errs.append(e)
r = rate(errs, dts)
print("observed rates in dt:", " ".join(f"{x:.2f}" for x in r))
check(all(0.8 < x < 1.3 for x in r), "first-order convergence in time (backward Euler)")
check(errs[-1] < 2e-2, f"start-up error {errs[-1]:.2e} < 2e-2 at dt = {dts[-1]}")

tau, dts2, errs = 0.02, [0.005, 0.0025, 0.00125], []
for dt in dts2:
    X, U, p = solve(dt, T, inlet=f"{G * L}*(1-exp(-t/{tau}))", scheme="bdf2")
    ue = exact_ramped(X[:, 1], T, tau)
    e = np.max(np.abs(U[:, 0] - ue)) / np.max(ue)
    print(f"BDF2, ramped start-up (tau = {tau}), dt = {dt}: max rel. error at t = {T}: {e:.3e}")
    errs.append(e)
r = rate(errs, dts2)
print("BDF2 observed rates in dt:", " ".join(f"{x:.2f}" for x in r))
check(all(1.8 < x < 2.3 for x in r), "second-order convergence in time (BDF2, ramped start-up against its series solution)")
finish()
