#!/usr/bin/python3
"""The axisymmetric forms (-axisymmetric: (x, y) = (z, r), r-weighted, hoop terms) against exact
solutions, on 2 ranks, on meshes/tube2d-axisymmetric.geo (lumen r < R = 0.5, wall R < r < 0.6).

1. Steady Poiseuille flow in the tube, u_z = G/(4μ)(R² − r²), p = G(L − z) (one step of
   Δt = 1e8): P2–P1 contains it, so the discrete solution is exact to round-off (the r weight
   and the pressure's hoop term −p v_r; the plane forms give G/(2μ)(R² − r²)). With the outlet
   resistance effect (traction −R_o Q n, Q = ∫ u_z r dr, the flux without its 2π) the gradient
   falls to G' = G/(1 + R_o R⁴/(16 μ L)) and the outlet pressure is R_o Q: the r-weighted flux.
2. Stokes stagnation flow u = (−2z, r), p = p0 (velocity given on the interface and the outlet,
   the traction p0 + 4μ at the inlet): divergence-free only with the hoop term u_r/r, a Stokes
   solution only with the hoop viscous term 2μ u_r/r² (Δu_r − u_r/r² = 0), linear, so exact.
3. Start-up flow from rest under the constant gradient G (Bessel series with the zeros λ_n of
   J0): u = G/(4μ)(R² − r²) − Σ 2GR²/(μ λ_n³ J1(λ_n)) J0(λ_n r/R) exp(−ν λ_n² t/R²); backward
   Euler: the error at t = T falls at rate 1 in Δt (the r-weighted mass term).
4. The thick wall, static (one step of 1e3 s): a cylinder under the inner pressure P with both
   ends held axially (plane strain, u_z = 0): Lamé's u_r = (1+ν)P a²/(E(b²−a²)) ((1−2ν) r + b²/r);
   the P2 error at the wall nodes falls at rate ≈ 3 under refinement (the hoop strain u_r/r).
5. The membrane wall (-wall_model membrane, paper eq. 6.1; the lumen alone), static under the
   inner pressure P: E β η = P with the cylinder's β = h_s/((1 − ν²)R²) from the mesh curvature,
   η = P R²(1 − ν²)/(E h_s) on every interface node; the tangential displacement stays ≈ 0 (the
   penalty of V_m).
6. The membrane, coupled: a smooth pulse on a 30 cm tube travels at the Moens–Korteweg speed of
   the membrane, c = sqrt(E h_s/(2 ρ_f R (1 − ν²))) (the tube law dA/dp = 2πR/(E β)), measured
   from the arrival times of the displacement peak at z = 5 and 15 (as tests/test_pulse_speed.py).
7. The membrane's β from the curvature of a curved Σ: the paper's aneurysm (radius 1 → 2.5 → 1
   by a sinusoid), static under a uniform P: the membrane equation is local, E β(z) η_n = P,
   with β = h_s/(1 − ν²)(κ_a² + κ_b² + 2ν κ_a κ_b) from the exact principal curvatures of
   r = R(z); η_n at the interface nodes against P/(E β(z)) converges under refinement (rate ≈ 2;
   β is taken per face from the mesh polyline, the normal is the nodal normal).
"""
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, peak, rate, read_fields, read_interface, run

mu, rho, G, R, L = 1.0, 1.0, 8.0, 0.5, 1.0
AXI = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_geo_set", f"L={L}",
       "-time_scheme", "be", "-allow_unused_options"]  # (the case's backflow options stay unused where a section carries a velocity)
CHANNEL = ["-mu", mu, "-rho_f", rho, "-convection", 0, "-bc_list", "axis,inlet,outlet,interface,wall_ends",
           "-bc_interface_type", "noslip", "-bc_wall_ends_type", "clamped", "-bc_inlet_fix_components", 1,
           "-bc_outlet_type", "pressure", "-bc_outlet_value", 0, "-bc_outlet_fix_components", 1]


LAST = {}  # the last run's vertex fields


def solve(dt, T, extra, h=0.1, fluid=True):
    out = outdir("axisymmetric")
    run(AXI + ["-mesh_h", h, "-dt", dt, "-T", T, "-output_dir", out] + extra, ranks=2)
    f = read_fields(f"{out}/fields.h5")
    LAST.update(f)
    sel = f["X"][:, 1] <= R + 1e-12 if fluid else f["X"][:, 1] >= R - 1e-12
    return f["X"][sel], f["velocity_vector"][sel], f["pressure_scalar"][sel], (f["wall_displacement_vector"][sel] if not fluid else None)


# 1. Poiseuille
X, U, p, _ = solve(1e8, 1e8, CHANNEL + ["-bc_inlet_value", G * L])
ue = G / (4 * mu) * (R**2 - X[:, 1] ** 2)
e_u, e_p = np.max(np.abs(U[:, 0] - ue)) / np.max(ue), np.max(np.abs(p - G * (L - X[:, 0]))) / (G * L)
print(f"steady Poiseuille in the tube: max rel. error u_z {e_u:.2e}, p {e_p:.2e}, max |u_r| {np.max(np.abs(U[:, 1])):.1e}")
check(e_u < 1e-8 and e_p < 1e-8, "tube Poiseuille reproduced to round-off (P2-P1 contains it)")
on = np.abs(LAST["X"][:, 1] - R) < 1e-9  # the interface r = R: μ|∂u_z/∂r| = G R/2 along the flow
W = LAST["wall_shear_stress_vector"]
e_w = max(np.abs(W[on, 0] - G * R / 2).max(), np.abs(W[on, 1]).max()) / (G * R / 2)
print(f"steady Poiseuille in the tube: wall shear stress at {on.sum()} interface vertices, max rel. error {e_w:.2e} (G R/2 = {G * R / 2:g})")
check(on.sum() > 0 and e_w < 1e-8, "tube wall shear stress G R/2 (P2 contains it)")

R_o = 16 * mu * L / R**4  # the tube's own resistance: halves the flow
X, U, p, _ = solve(1e8, 1e8, CHANNEL + ["-bc_inlet_value", G * L, "-effects", "outlet_resistance", "-outlet_resistance", R_o])
Gr = G / (1 + R_o * R**4 / (16 * mu * L))
p_out = R_o * Gr * R**4 / (16 * mu)
e_u = np.max(np.abs(U[:, 0] - Gr / (4 * mu) * (R**2 - X[:, 1] ** 2))) / (Gr * R**2 / (4 * mu))
e_p = np.max(np.abs(p - p_out - Gr * (L - X[:, 0]))) / (G * L)
print(f"with outlet resistance R = {R_o:g}: outlet pressure R Q = {p_out:.4f}, max rel. error u_z {e_u:.2e}, p {e_p:.2e}")
check(e_u < 1e-8 and e_p < 1e-8, "outlet resistance: the r-weighted flux Q = int u_z r dr, to round-off")

# 2. stagnation flow
p0 = 1.0
X, U, p, _ = solve(1e8, 1e8, ["-mu", mu, "-convection", 0, "-moving_mesh", 0, "-bc_list", "axis,inlet,outlet,interface",
                              "-bc_interface_type", "velocity", "-bc_interface_ux", "-2*x", "-bc_interface_uy", "y",
                              "-bc_outlet_type", "velocity", "-bc_outlet_ux", "-2*x", "-bc_outlet_uy", "y", "-bc_inlet_value", p0 + 4 * mu])
e_u = np.max(np.abs(U[:, 0] + 2 * X[:, 0]) + np.abs(U[:, 1] - X[:, 1])) / 2.0
e_p = np.max(np.abs(p - p0)) / (4 * mu)  # (the residual inertia ρ/Δt·u ~ 1e-8 sets the floor)
print(f"Stokes stagnation flow u = (-2z, r): max rel. error u {e_u:.2e}, p {e_p:.2e}")
check(e_u < 1e-8 and e_p < 1e-7, "stagnation flow reproduced (the hoop terms of the divergence and the viscous stress)")


# 3. start-up flow
def bessel(n, x):
    th = np.linspace(0, np.pi, 401)
    return np.trapz(np.cos(n * th[None, :] - np.outer(x, np.sin(th))), th, axis=1) / np.pi


zeros = []
for k in range(1, 80):
    z = (k - 0.25) * np.pi
    for _ in range(8):
        z += bessel(0, np.array([z]))[0] / bessel(1, np.array([z]))[0]  # Newton, J0' = −J1
    zeros.append(z)
zeros = np.array(zeros)
J1z = bessel(1, zeros)


def startup(r, t):
    u = G / (4 * mu) * (R**2 - r**2)
    for lam, j1 in zip(zeros, J1z):
        u -= 2 * G * R**2 / (mu * lam**3 * j1) * bessel(0, lam * r / R) * np.exp(-mu / rho * lam**2 * t / R**2)
    return u


T, dts, errs = 0.05, [0.01, 0.005, 0.0025], []
for dt in dts:
    X, U, p, _ = solve(dt, T, CHANNEL + ["-bc_inlet_value", G * L], h=0.05)
    ex = startup(X[:, 1], T)
    e = np.max(np.abs(U[:, 0] - ex)) / np.max(ex)
    print(f"start-up flow, dt = {dt}: max rel. error at t = {T}: {e:.3e}")
    errs.append(e)
r = rate(errs, dts)
print("observed rates in dt:", " ".join(f"{x:.2f}" for x in r))
check(all(0.8 < x < 1.3 for x in r), "first-order convergence in time (backward Euler, r-weighted mass)")
check(errs[-1] < 2e-2, f"start-up error {errs[-1]:.2e} < 2e-2 at dt = {dts[-1]}")

# 4. Lamé cylinder
E, nu, P, hs = 1.3e6, 0.3, 2e4, 0.1
a, b = R, R + hs
lame = lambda r: (1 + nu) * P * a**2 / (E * (b**2 - a**2)) * ((1 - 2 * nu) * r + b**2 / r)
hs_list, errs = [0.1, 0.05, 0.025], []
for h in hs_list:
    layers = int(round(0.2 / h))
    out = outdir("axisymmetric")
    X, U, p, D = solve(1e3, 1e3, ["-E", E, "-nu", nu, "-mesh_geo_set", f"L={L},nwmin={layers}", "-bc_list", "axis,inlet,outlet,wall_ends",
                                  "-bc_inlet_value", P, "-bc_outlet_type", "pressure", "-bc_outlet_value", P,
                                  "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0], h=h, fluid=False)
    err = np.max(np.abs(D[:, 1] - lame(X[:, 1]))) / lame(a)
    uz = np.max(np.abs(D[:, 0])) / lame(a)
    print(f"h = {h:6.3f} ({layers} wall layers): max |u_r,h - u_r| / u_r(a) = {err:.3e}, max |u_z| / u_r(a) = {uz:.1e}")
    errs.append(err)
r = rate(errs, hs_list)
print("observed rates:", " ".join(f"{x:.2f}" for x in r))
check(errs[-1] < 1e-4, f"Lamé cylinder: finest-mesh relative error {errs[-1]:.2e} < 1e-4")
check(min(r) > 2.5, f"Lamé cylinder: convergence rate {min(r):.2f} > 2.5 (P2: 3 expected)")

# residual/Jacobian consistency of the axisymmetric thick wall and fluid (the hoop terms of the
# residual that a step from rest does not see: η_hist = 0 at the first step)
_, so, _ = run(["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", 0.2, "-T", 1e-3,
                "-effects", "wall_viscosity,tissue_stiffness", "-wall_viscosity", 300, "-tissue_stiffness", 1e5, "-check_jacobian", "-output_fields", 0,
                "-output_dir", outdir("axisymmetric")], ranks=2)
cons = [float(x) for x in re.findall(r"residual/Jacobian consistency ([-+0-9.eE]+)", so)]
print(f"axisymmetric thick tube: residual/Jacobian consistency at {len(cons)} steps, max {max(cons) if cons else float('nan'):.1e}")
check(len(cons) >= 3 and max(cons) < 1e-10, "axisymmetric residual and Jacobian agree (thick wall, fluid, effects)")

# 5. membrane, static
MEMBRANE = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric-membrane.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-time_scheme", "be"]
ex = P * R**2 * (1 - nu**2) / (E * hs)
for h in (0.1, 0.05):
    out = outdir("membrane")
    _, so, _ = run(MEMBRANE + ["-mesh_h", h, "-mesh_geo_set", f"wall=0,L={L}", "-dt", 1e3, "-T", 1e3, "-E", E, "-nu", nu, "-membrane_thickness", hs,
                               "-bc_inlet_value", P, "-bc_outlet_type", "pressure", "-bc_outlet_value", P, "-output_dir", out], ranks=2)
    d = read_interface(f"{out}/interface.h5")["displacement"][-1]
    e_n, e_t = np.max(np.abs(d[:, 1] - ex)) / ex, np.max(np.abs(d[:, 0])) / ex
    print(f"membrane, static, h = {h}: max |eta_r - P R^2 (1-nu^2)/(E h_s)| / that = {e_n:.2e}, max |eta_z| / that = {e_t:.1e}")
    check(e_n < 1e-6 and e_t < 1e-6, f"membrane static h = {h}: beta of the cylinder from the mesh, E beta eta = P")

# 6. membrane, pulse speed
c0 = np.sqrt(E * hs / (2 * 1.0 * R * (1 - nu**2)))
out = outdir("membrane")
run(MEMBRANE + ["-mesh_h", 0.2, "-mesh_geo_set", "wall=0,L=30", "-dt", 1e-3, "-T", 0.06, "-bc_inlet_value", "(t<0.01)*2e4*sin(pi*t/0.01)^2",
                "-output_fields", 0, "-output_dir", out], ranks=2)
dd = read_interface(f"{out}/interface.h5")
Pts, t, D = dd["points"], dd["times"], dd["displacement"]


def arrival(z0):
    return peak(t, D[:, int(np.argmin(np.abs(Pts[:, 0] - z0))), 1], f"at z={z0}")


(t1, a1), (t2, a2) = arrival(5.0), arrival(15.0)
c = 10.0 / (t2 - t1)
print(f"membrane pulse: peak at z=5: t={t1*1e3:.2f} ms, eta={a1:.4f}; at z=15: t={t2*1e3:.2f} ms, eta={a2:.4f}; speed {c:.1f} cm/s, Moens-Korteweg {c0:.1f} cm/s, ratio {c/c0:.4f}")
check(abs(c / c0 - 1) < 0.03, f"membrane pulse speed within 3% of Moens-Korteweg ({100*(c/c0-1):+.2f}%)")

# 7. β on the aneurysm's curved Σ
Ea, La, R0, Rm = 1e7, 6.0, 1.0, 2.5


def beta_exact(z):
    k = 2 * np.pi / La
    r, r1, r2 = R0 + (Rm - R0) * (1 - np.cos(k * z)) / 2, (Rm - R0) / 2 * k * np.sin(k * z), (Rm - R0) / 2 * k**2 * np.cos(k * z)
    ka, kb = -r2 / (1 + r1**2) ** 1.5, 1 / (r * np.sqrt(1 + r1**2))
    return hs / (1 - nu**2) * (ka**2 + kb**2 + 2 * nu * ka * kb), r1


hl, errs = [0.2, 0.1, 0.05], []
for h in hl:
    out = outdir("membrane")
    run(["-options_file", f"{OPTIONS}/aneurysm2d-membrane.opts", "-mesh", f"{MESHES}/aneurysm2d-axisymmetric.geo", "-mesh_h", h, "-mesh_geo_set", f"np={int(round(12 / h)) + 1}",
         "-E_param", "constant", "-E_values", Ea, "-nu", nu, "-membrane_thickness", hs, "-dt", 1e3, "-T", 1e3, "-bc_list", "axis,inlet,outlet",
         "-bc_inlet_type", "pressure", "-bc_inlet_value", P, "-bc_outlet_type", "pressure", "-bc_outlet_value", P, "-allow_unused_options",
         "-output_fields", 0, "-output_dir", out], ranks=2)
    dd = read_interface(f"{out}/interface.h5")
    z, Dn = dd["points"][:, 0], dd["displacement"][-1]
    b, r1 = beta_exact(z)
    eta_n = (Dn[:, 1] - r1 * Dn[:, 0]) / np.sqrt(1 + r1**2)
    errs.append(np.max(np.abs(eta_n * Ea * b / P - 1)))
    print(f"aneurysm, static, h = {h}: exact beta in [{b.min():.4f}, {b.max():.4f}]; max |E beta eta_n / P - 1| = {errs[-1]:.3e}")
r = rate(errs, hl)
print("observed rates:", " ".join(f"{x:.2f}" for x in r))
check(errs[-1] < 0.01 and min(r) > 1.5, f"the membrane's beta on the curved interface: error {errs[-1]:.2e} < 1 %, rate {min(r):.2f} > 1.5")
finish()
