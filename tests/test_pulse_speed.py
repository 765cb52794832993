#!/usr/bin/python3
"""Coupled: a smooth pressure pulse travels along the wall of a long 2D pipe at the thin-wall
(Moens–Korteweg-type) speed of the ring model, c = sqrt(K R / ρ_f), K = E h/((1−ν²)R²).

30 cm pipe, P(t) = 2e4 sin²(πt/0.01) for t < 10 ms. The speed is measured from the arrival
times of the displacement peak at x = 5 and x = 15 cm (parabolic fit through the sampled
maximum). Tolerance 3 %: the strip's own compliance across its thickness lowers c by ≈1.6 %
(P h/E' against P/K), and the pulse (wavelength ≈ 5 cm ≈ 10 R) is mildly dispersive; the
measured deviation is reported in docs/verification.md.
"""
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, peak, read_interface, run

E, nu, hs, R, rho = 1.3e6, 0.3, 0.1, 0.5, 1.0
c0 = np.sqrt(E * hs / ((1 - nu**2) * R**2) * R / rho)

out = outdir("pulse")
run(["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2,
     "-mesh_geo_set", "L=30", "-T", 0.04, "-bc_inlet_value", "(t<0.01)*2e4*sin(pi*t/0.01)^2",
     "-output_fields", 0, "-output_dir", out], ranks=2)
d = read_interface(f"{out}/interface.h5")
P, Nrm, t, D = d["points"], d["normals"], d["times"], d["displacement"]
upper = np.where(Nrm[:, 1] > 0.5)[0]


def arrival(x0):
    i = upper[np.argmin(np.abs(P[upper, 0] - x0))]
    return peak(t, D[:, i, :] @ Nrm[i], f"at x={x0}")


(t1, a1), (t2, a2) = arrival(5.0), arrival(15.0)
c = 10.0 / (t2 - t1)
print(f"peak at x=5: t={t1*1e3:.2f} ms, eta_n={a1:.4f}; at x=15: t={t2*1e3:.2f} ms, eta_n={a2:.4f}")
print(f"measured speed {c:.1f} cm/s, thin-wall estimate {c0:.1f} cm/s, ratio {c/c0:.4f}")
check(abs(c / c0 - 1) < 0.03, f"pulse speed within 3% of sqrt(KR/rho_f) ({100*(c/c0-1):+.2f}%)")
check(0.005 < a1 < 0.05, f"peak displacement {a1:.4f} cm of the order P R^2(1-nu^2)/(E h) = 0.035 cm")
finish()
