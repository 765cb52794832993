#!/usr/bin/python3
"""Flow-rate inlet (-bc_<name>_type flow) in 3D and under -axisymmetric, rigid tubes (interface at
no-slip), Stokes flow with ρ = 1e-3 (quasi-steady), an RCR outlet that measures the flux with the
step system's flux functional Q = ∫ u_h·n ds (2π ∫ u_h·n r dr), 2 ranks, 2 steps each:
1. 3D tube (meshes/tube3d.geo, h = 0.3, a faceted circle): the imposed flux reaches the outlet
   equal to Q to round-off, with the inlet listed before and after the no-slip interface (the
   profile vanishes on the rim's nodes, so the order of the two essential conditions does not
   matter; before the rim was zeroed, the rim's edge midpoints carried 0.6 % of the flux, which
   the interface's no-slip removed).
   With Womersley's profile (a periodic file, α₁ = 27): the outlet's flux is Q(t) to round-off (the
   profile's harmonic corrections carry no discrete flux).
2. Axisymmetric tube (meshes/tube2d-axisymmetric.geo, L = 1, h = 0.1): Q to round-off, the
   velocity is Poiseuille's 2Q/(πR²)(1 − r²/R²) and the pressure falls by 8μLQ/(πR⁴) from the
   Windkessel's P at the outlet (the physical flux 2π ∫ u r dr, not ∫ u r dr).
3. Womersley's profile (-bc_inlet_flow_profile womersley) on the axisymmetric rigid tube, Navier–
   Stokes (ρ = 1, ν = 0.15, period 1: α₁ = 3.2, α₂ = 4.6), Q(t) = Q̄ (1 + 0.8 sin ωt + 0.3 cos 2ωt)
   from a periodic file of 401 rows (its period starting at t0 = 0.25, holding Q/2, scaled by 2),
   BDF2, Δt = T/100, three periods from rest: in the third (the start's transient has decayed by
   e^{−5.78 ν t/R²} ≈ 1e-3) every fluid node's axial velocity is within 0.5 % of the exact centreline
   speed's peak from the exact Womersley solution of the analytic Q, the inlet's nodes within 1e-4 (fully developed:
   the imposed profile must be the Navier–Stokes solution, or the flow would re-develop from the
   inlet), the radial velocity is nil, and the pressure drop over the tube is the exact
   −∂p/∂z = ρ Re Σ i n ω Q̂_n e^{inωt}/(πR² w̄_n) + 8μQ̄/(πR⁴) within 1 % of its amplitude; the
   reference is computed here with SciPy's Bessel functions, not ifsi's. The same run with
   Poiseuille's profile must miss it at the inlet's nodes by more than 5× the velocity tolerance over
   its first half period (the test sees the difference).
"""
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_fields, run

RCR = re.compile(r"^rcr +(\d+) +t = (\S+) +outlet +Q = (\S+) +P_c = (\S+) +P = (\S+)", re.M)
Q0, mu = 0.7, 1.0
common = ["-rho_f", 1e-3, "-mu", mu, "-convection", 0, "-moving_mesh", 0, "-time_scheme", "be", "-dt", 0.05, "-T", 0.1,
          "-bc_inlet_type", "flow", "-bc_inlet_flow_value", Q0, "-bc_inlet_value", "",
          "-bc_interface_type", "noslip", "-bc_outlet_type", "rcr", "-bc_outlet_rcr_Rp", 10, "-bc_outlet_rcr_C", 0.01,
          "-bc_outlet_rcr_Rd", 100, "-bc_outlet_backflow", "none", "-output_every", 100, "-allow_unused_options"]


def forward(opts, after=(), stdout=None):
    out = outdir("flow-inlet")
    _, so, _ = run(opts + common + list(after) + ["-output_dir", out], ranks=2)
    if stdout is not None:
        stdout.append(so)
    return out, np.array([[float(x) for x in m[1:]] for m in RCR.findall(so)])


for order in ("inlet,outlet,interface,wall_ends", "interface,wall_ends,inlet,outlet"):
    _, h = forward(["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-bc_list", order])
    e = np.max(np.abs(h[:, 1] - Q0)) / Q0 if len(h) == 2 else np.inf
    print(f"3D tube, -bc_list {order}: outlet flux {', '.join(f'{q:.12f}' for q in h[:, 1])} (Q = {Q0}), relative error {e:.1e}")
    check(e < 1e-10, f"3D, -bc_list {order}: the imposed flux Q reaches the outlet to round-off")
# the Windkessel in 3D: its P_c is the backward Euler of C dP_c/dt = Q − P_c/R_d (P_d = P_c(0) = 0) with
# the measured Q (to the 11 digits of the rcr lines) and P = P_c + R_p Q: the 3D flux functional and the
# implicit coupling give the ODE's own discretisation (its convergence to the exact response is
# rcr_outlet's, in 2D). (The fluid's pressure on this coarse tube's outlet, h = 0.3 for R = 0.5, is not
# P: 18.4 on average against 13.5, the profile re-developing on the faceted section; not checked here.)
Rp, C, Rd, dt = 10.0, 0.01, 100.0, 0.05
pc, er = 0.0, 0.0
for t, q, Pc, P in h:
    pc = (pc + dt * q / C) / (1 + dt / (Rd * C))
    er = max(er, abs(Pc - pc) / pc, abs(P - (Pc + Rp * q)) / P)
print(f"3D tube, RCR outlet: P_c and P against backward Euler of the Windkessel's ODE with the measured Q: {er:.1e}")
check(er < 1e-9, "3D: the Windkessel's response is the backward Euler of its ODE")

# Womersley's profile in 3D: its corrections carry no discrete flux, so the outlet sees the file's
# Q(t) itself (ρ = 1, μ = 0.01, period 0.2: α₁ = 0.489 √(2π/0.2/0.01) = 27 on the faceted section's
# R = √(A/π) = 0.489, α₁₀ = 87: the Hankel branch of its Bessel functions); and the inlet's nodal
# velocity is A s(ξ) + Re(c w₁(ξ)) with SciPy's w₁ at the run's printed centroid and R (three real
# unknowns fitted: the shape, not the discrete normalisation, is checked, to the 6 digits of the print)
from scipy.special import jv  # noqa: E402

wdir = outdir("flow-inlet-3d-womersley")
tq = np.linspace(0, 0.2, 41)
np.savetxt(f"{wdir}/Q.dat", np.column_stack([tq, Q0 * (1 + 0.5 * np.sin(2 * np.pi * tq / 0.2))]))
so3 = []
out3, h = forward(["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-bc_list", "inlet,outlet,interface,wall_ends"],
                  ["-bc_inlet_flow_value", "", "-bc_inlet_flow_file", f"{wdir}/Q.dat", "-bc_inlet_flow_periodic", "-bc_inlet_flow_profile", "womersley",
                   "-rho_f", 1.0, "-mu", 0.01, "-output_every", 1], stdout=so3)
qt = np.interp(h[:, 0], tq, Q0 * (1 + 0.5 * np.sin(2 * np.pi * tq / 0.2))) if len(h) == 2 else np.full(2, np.inf)
e = np.max(np.abs(h[:, 1] - qt)) / Q0 if len(h) == 2 else np.inf
print(f"3D tube, Womersley profile: outlet flux {', '.join(f'{q:.12f}' for q in h[:, 1])} against Q(t) {', '.join(f'{q:.12f}' for q in qt)}, relative error {e:.1e}")
check(e < 1e-10, "3D, Womersley profile: the imposed flux is Q(t) to round-off")
geo = re.search(r"Poiseuille radius (\S+), centre \((\S+), (\S+), (\S+)\)", so3[0])
wl = re.search(r"Womersley profile, period (\S+), nu (\S+), alpha_1 = (\S+),", so3[0])
Rw, cw = float(geo[1]), np.array([float(geo[k].rstrip(",")) for k in (2, 3, 4)])
a1 = Rw * np.sqrt(2 * np.pi / 0.2 / 0.01)
check(wl is not None and abs(float(wl[3]) / a1 - 1) < 1e-5, f"3D: the run prints its Womersley profile, alpha_1 = {wl[3] if wl else '?'} (R sqrt(omega/nu) = {a1:.5g})")
f3 = read_fields(f"{out3}/fields.h5", step=0)  # t = 0.05, a quarter period: Q's oscillation at its peak
X3, u3 = f3["X"], f3["velocity_vector"]
inl3 = (np.abs(X3[:, 0]) < 1e-9) & (np.hypot(X3[:, 1], X3[:, 2]) <= 0.5 + 1e-9)
xi3 = np.hypot(X3[inl3, 1] - cw[1], X3[inl3, 2] - cw[2]) / Rw
w1 = np.where(xi3 < 1, 1 - jv(0, (1j) ** 1.5 * a1 * np.minimum(xi3, 1)) / jv(0, (1j) ** 1.5 * a1), 0)
basis = np.column_stack([np.maximum(0, 1 - xi3**2), w1.real, -w1.imag])
coef, *_ = np.linalg.lstsq(basis, u3[inl3, 0], rcond=None)
fit_err = np.max(np.abs(basis @ coef - u3[inl3, 0])) / np.max(np.abs(u3[inl3, 0]))
poi_err = np.max(np.abs(basis[:, :1] @ np.linalg.lstsq(basis[:, :1], u3[inl3, 0], rcond=None)[0] - u3[inl3, 0])) / np.max(np.abs(u3[inl3, 0]))
print(f"3D tube, Womersley profile at the inlet's {inl3.sum()} nodes: A s + Re(c w1) fits to {fit_err:.1e} of the peak (A s alone: {poi_err:.1e})")
check(fit_err < 1e-6 and poi_err > 1e-2, "3D: the inlet's nodal velocity is Poiseuille's shape plus Womersley's w1 (SciPy) at the section's centroid and R")

R, L = 0.5, 1.0
out, h = forward(["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", 0.1,
                  "-mesh_geo_set", f"L={L}", "-bc_list", "axis,inlet,outlet,interface", "-bc_inlet_backflow", "none",
                  "-bc_outlet_fix_components", 1, "-bdf_restart_times", 1])
e = np.max(np.abs(h[:, 1] - Q0)) / Q0 if len(h) == 2 else np.inf
f = read_fields(f"{out}/fields.h5")
X, p, u = f["X"], f["pressure_scalar"], f["velocity_vector"]
fl = X[:, 1] <= R + 1e-12
outl, inl = fl & (np.abs(X[:, 0] - L) < 1e-9), fl & (np.abs(X[:, 0]) < 1e-9)
P = h[-1, 3]
ep = max(np.max(np.abs(p[outl] - P)), np.max(np.abs(p[inl] - P - 8 * mu * L * Q0 / (np.pi * R**4)))) / P
umax = 2 * Q0 / (np.pi * R**2)
eu = np.max(np.abs(u[fl, 0] - umax * (1 - X[fl, 1] ** 2 / R**2))) / umax
print(f"axisymmetric tube: outlet flux error {e:.1e}; pressure against P + Poiseuille drop {ep:.1e}; velocity against Poiseuille {eu:.1e}")
check(e < 1e-10, "axisymmetric: the imposed flux 2 pi int u r dr = Q reaches the outlet to round-off")
check(ep < 1e-6 and eu < 1e-6, "axisymmetric: Poiseuille velocity and pressure drop 8 mu L Q/(pi R^4) from the Windkessel's P")


def womersley(profile, periods, h, steps):
    """errors of the axisymmetric run against the exact Womersley solution over its last period (or
    half period): the axial velocity at every fluid node and at the inlet's, the radial velocity, the
    pressure drop"""
    import h5py
    from scipy.special import jv

    rho, nu, period, Qm = 1.0, 0.15, 1.0, 0.7
    w = 2 * np.pi / period
    Qhat = {1: -0.8j * Qm, 2: 0.3 * Qm}  # Q = Qm + Re Σ Qhat_n e^{i n w t}
    out = outdir("flow-inlet-womersley")
    # the file's period starts at t0 = 0.25 and holds Q/2 (-bc_inlet_flow_scale 2): the phase reference
    # and the scale of the Fourier coefficients are part of what is checked
    tf = 0.25 + np.linspace(0, period, 401)
    np.savetxt(f"{out}/Q.dat", np.column_stack([tf, 0.5 * Qm * (1 + 0.8 * np.sin(w * tf) + 0.3 * np.cos(2 * w * tf))]), header="t Q/2 (cm^3/s)")
    opts = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", h,
            "-mesh_geo_set", f"L={L}", "-bc_list", "axis,inlet,outlet,interface", "-rho_f", rho, "-mu", rho * nu, "-convection", 1,
            "-moving_mesh", 0, "-time_scheme", "bdf2", "-dt", period / steps, "-T", periods * period, "-bc_inlet_type", "flow",
            "-bc_inlet_flow_file", f"{out}/Q.dat", "-bc_inlet_flow_periodic", "-bc_inlet_flow_scale", 2, "-bc_inlet_value", "",
            "-bc_inlet_backflow", "none", "-bc_interface_type", "noslip", "-bc_outlet_type", "pressure", "-bc_outlet_value", 0,
            "-bc_outlet_backflow", "none", "-bc_outlet_fix_components", 1, "-output_every", max(1, steps // 20), "-output_dir", out,
            "-allow_unused_options"]
    if profile != "poiseuille":
        opts += ["-bc_inlet_flow_profile", profile]
    run(opts, ranks=2)
    with h5py.File(f"{out}/fields.h5", "r") as f:
        times = f["time"][...].ravel()
    # ParaView's entry: the XDMF time series (PETSc's petsc_gen_xdmf.py) has one grid per output
    # step with the fields a user looks at
    import xml.etree.ElementTree as ET
    try:
        grids = [g for g in ET.parse(f"{out}/fields.xmf").getroot().iter("Grid") if g.attrib.get("GridType") == "Uniform"]
    except (OSError, ET.ParseError):
        grids = []
    names = {a.attrib.get("Name") for g in grids for a in g.findall("Attribute")}
    check(len(grids) == len(times) and {"velocity_vector", "pressure_scalar", "wall_shear_stress_vector"} <= names,
          f"fields.xmf: {len(grids)} time grids for {len(times)} output steps, with velocity, pressure and wall shear stress")
    Lam = {n: (1j) ** 1.5 * R * np.sqrt(n * w / nu) for n in Qhat}
    mean = {n: 1 - 2 * jv(1, Lam[n]) / (Lam[n] * jv(0, Lam[n])) for n in Qhat}
    eu = ei = er = ep = Gamp = 0.0
    # the scale of the velocity errors: the exact centreline speed's peak over a period
    tt = np.linspace(0, period, 1001)
    uamp = np.max(2 * Qm / (np.pi * R**2) + sum(np.real(q * np.exp(1j * n * w * tt) * (1 - 1 / jv(0, Lam[n])) / (np.pi * R**2 * mean[n])) for n, q in Qhat.items()))
    for k, t in enumerate(times):
        if t < (periods - 1) * period - 1e-9:  # the last period (all of a shorter run)
            continue
        fk = read_fields(f"{out}/fields.h5", step=k)
        X, u, p = fk["X"], fk["velocity_vector"], fk["pressure_scalar"]
        fl = X[:, 1] <= R + 1e-12
        xi = X[fl, 1] / R
        ue = 2 * Qm / (np.pi * R**2) * (1 - xi**2)
        G = 8 * rho * nu * Qm / (np.pi * R**4)
        for n, q in Qhat.items():
            e = np.exp(1j * n * w * t)
            ue = ue + np.real(q * e * (1 - jv(0, Lam[n] * xi) / jv(0, Lam[n])) / (np.pi * R**2 * mean[n]))
            G = G + np.real(rho * 1j * n * w * q * e / (np.pi * R**2 * mean[n]))
        Gamp = max(Gamp, abs(G))
        eu = max(eu, np.max(np.abs(u[fl, 0] - ue)) / uamp)
        atinl = np.abs(X[fl, 0]) < 1e-9
        ei = max(ei, np.max(np.abs(u[fl, 0][atinl] - ue[atinl])) / uamp)
        er = max(er, np.max(np.abs(u[fl, 1])) / uamp)
        inl, outl = fl & (np.abs(X[:, 0]) < 1e-9), fl & (np.abs(X[:, 0] - L) < 1e-9)
        ep = max(ep, abs(np.mean(p[inl]) - np.mean(p[outl]) - G * L))
    return eu, ei, er, ep / (Gamp * L)


import sys
h, steps = float(sys.argv[1]) if len(sys.argv) > 1 else 0.1, int(sys.argv[2]) if len(sys.argv) > 2 else 100
eu, ei, er, ep = womersley("womersley", 3, h, steps)
print(f"axisymmetric tube, Womersley inlet profile, h = {h}, dt = T/{steps}, against the exact Womersley flow (third period): axial velocity "
      f"{eu:.2e} (at the inlet's nodes {ei:.2e}), radial {er:.2e} of the amplitude; pressure drop {ep:.2e} of its amplitude")
tol_u, tol_p = 5e-3, 1e-2
check(eu < tol_u and er < tol_u and ep < tol_p, "Womersley inlet: the flow is Womersley's exact solution (velocity within 0.5 %, pressure drop 1 %)")
check(ei < 1e-4, "Womersley inlet: the imposed profile is the exact one (SciPy's Bessel functions) within 1e-4 (the file's 401 samples)")
eu, ei, er, ep = womersley("poiseuille", 0.5, h, steps)
print(f"axisymmetric tube, Poiseuille inlet profile, its first half period: at the inlet's nodes {ei:.2e} of the amplitude from Womersley's")
check(ei > 5 * tol_u, "Poiseuille inlet: misses Womersley's profile by more than 5x the velocity tolerance (the test can see a wrong profile)")
finish()
