#!/usr/bin/python3
"""The axisymmetric manufactured solution of tests/test_ale_mms.cpp (ExactAxiAt): prints its
velocity, gradient, pressure and body force as C, with sympy's common subexpressions. The
solution comes from the Stokes stream function ψ = g sin(αz) sin(βr): u_z = ψ_r/r, u_r = −ψ_z/r,
divergence-free in the axisymmetric sense (asserted); f = ρ(∂_t u + C (u·∇)u) − μ(Δu_z,
Δu_r − u_r/r²) + ∇p, Δ = ∂_zz + ∂_rr + (1/r)∂_r; u ∝ g(t), so ∂_t u = (∂u/∂g) g'."""
import sympy as sp
z, r, g, gd, C, a, b, c0, rho, mu = sp.symbols('z r g gdot conv kAlpha kBeta kC0 kRho kMu', real=True)
psi = g*sp.sin(a*z)*sp.sin(b*r)
uz = sp.diff(psi, r)/r
ur = -sp.diff(psi, z)/r
p = g*(c0 + sp.cos(z)*sp.cos(r))
div = sp.simplify(sp.diff(r*ur, r)/r + sp.diff(uz, z))
assert div == 0
lap = lambda f: sp.diff(f, z, 2) + sp.diff(f, r, 2) + sp.diff(f, r)/r
dt = lambda f: sp.diff(f, g)*gd   # u ∝ g(t)
fz = rho*(dt(uz) + C*(uz*sp.diff(uz, z) + ur*sp.diff(uz, r))) - mu*lap(uz) + sp.diff(p, z)
fr = rho*(dt(ur) + C*(uz*sp.diff(ur, z) + ur*sp.diff(ur, r))) - mu*(lap(ur) - ur/r**2) + sp.diff(p, r)
exprs = [uz, ur, sp.diff(uz, z), sp.diff(uz, r), sp.diff(ur, z), sp.diff(ur, r), p, fz, fr]
names = ['e.u[0]', 'e.u[1]', 'e.grad[0]', 'e.grad[1]', 'e.grad[2]', 'e.grad[3]', 'e.p', 'e.f[0]', 'e.f[1]']
rep, red = sp.cse(exprs)
for s, e in rep:
    print(f"  const PetscReal {s} = {sp.ccode(e)};")
for n, e in zip(names, red):
    print(f"  {n} = {sp.ccode(e)};")
