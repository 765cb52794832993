#include "ifsi/step_system.hpp"

#include "ifsi/gather.hpp"
#include "ifsi/kernels/fsi.hpp"
#include "ifsi/log.hpp"
#include "ifsi/physics_modules.hpp"
#include "ifsi/step_solver.hpp"

#include <algorithm>
#include <cmath>

namespace ifsi {

StiffnessBasis ConstantStiffness()
{
  return [](Discretization &disc) { return SetStiffnessMap(disc, [](PetscInt, const PetscReal *) { return 1.0; }); };
}

AffinePiece StiffnessPiece(StiffnessBasis phi) { return {std::move(phi), kernels::C_EW, 1}; }

PetscErrorCode StepSystem::SetConstants(PetscReal base, PetscReal t, const std::vector<std::pair<int, PetscReal>> &weights)
{
  PetscDS     ds;
  PetscScalar c[kernels::C_NUM] = {0};
  PetscFunctionBeginUser;
  c[kernels::C_RHOF]  = ph_.rho_f;
  c[kernels::C_RHOS]  = ph_.rho_s;
  c[kernels::C_MU]    = ph_.mu;
  c[kernels::C_NU]    = ph_.nu;
  c[kernels::C_DT]    = ph_.dt / ph_.StepBdf(StepOf(t)).a0; // η^{n+1} = η_hist + C_DT w, time derivatives (y − y_hist)/C_DT
  c[kernels::C_BETA0] = ph_.beta0();
  c[kernels::C_BASE]  = base;
  for (const auto &[k, v] : weights) c[k] += v;
  c[kernels::C_CONV]  = ph_.convection ? 1.0 : 0.0;
  c[kernels::C_AXI]   = ph_.axisymmetric ? 1.0 : 0.0;
  c[kernels::C_HS]    = ph_.membrane_thickness;
  c[kernels::C_SLIP]  = ph_.membrane_slip_penalty;
  c[kernels::C_GEOM]  = ph_.wall_geometric ? 1.0 : 0.0;
  for (const PressureBC &pb : disc_->bcs.pressure) {
    c[kernels::C_BF_KIND0 + pb.slot] = pb.backflow;
    c[kernels::C_BF_BETA0 + pb.slot]  = pb.backflow == kernels::BF_NONE ? 0.0 : (pb.backflow_beta >= 0 ? pb.backflow_beta : ph_.backflow_beta);
    c[kernels::C_BF_BETAN0 + pb.slot] = pb.backflow_normal_beta;
    try {
      c[kernels::C_PRES0 + pb.slot] = pb.P(0, 0, 0, t);
      // a Windkessel outlet's explicit pressure from the stored P_c (include/ifsi/windkessel.hpp)
      if (pb.rcr >= 0) c[kernels::C_PRES0 + pb.slot] += pb.wk.ExplicitPressure(PetscRealPart(c[kernels::C_DT]), disc_->bcs.pcHist[pb.rcr]);
    } catch (const std::exception &e) {
      SETERRQ(PETSC_COMM_SELF, PETSC_ERR_USER_INPUT, "boundary '%s': %s", pb.name.c_str(), e.what());
    }
    PetscCheck(std::isfinite(PetscRealPart(c[kernels::C_PRES0 + pb.slot])), PETSC_COMM_SELF, PETSC_ERR_USER_INPUT, "boundary '%s': pressure is not finite at t = %g", pb.name.c_str(), (double)t);
  }
  PetscCall(DMGetDS(disc_->dm, &ds));
  PetscCall(PetscDSSetConstants(ds, kernels::C_NUM, c));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::AssembleTerms(Mat J, Vec r, bool reference, const std::vector<char> *cells)
{
  PetscFunctionBeginUser;
  PetscCall(PetscLogEventBegin(reference ? log_->refAssembly : log_->cellAssembly, 0, 0, 0, 0));
  PetscBool pattern = PETSC_FALSE; // a MATPREALLOCATOR collects the entries inserted (it has no values to zero)
  if (J) PetscCall(PetscObjectTypeCompare((PetscObject)J, MATPREALLOCATOR, &pattern));
  if (J && !pattern) PetscCall(MatZeroEntries(J));
  if (r) PetscCall(VecZeroEntries(fLoc_));
  if (reference) {
    if (J) PetscCall(DMPlexSNESComputeJacobianFEM(disc_->dm, xbcLoc_, J, J, NULL));
    if (r) PetscCall(DMPlexSNESComputeResidualFEM(disc_->dm, xbcLoc_, fLoc_, NULL));
  } else {
    PetscDS            ds;
    PetscInt           nc;
    const PetscScalar *c;
    PetscCall(DMGetDS(disc_->dm, &ds));
    PetscCall(PetscDSGetConstants(ds, &nc, &c));
    PetscCall(cells_.Assemble(xbcLoc_, disc_->auxLoc, nc, c, J, r ? fLoc_.get() : NULL, cells));
    PetscCall(PetscLogEventBegin(log_->boundaryTerms, 0, 0, 0, 0));
    PetscCall(cells_.AssembleFaces(xbcLoc_, disc_->auxLoc, nc, c, J, r ? fLoc_.get() : NULL));
    PetscCall(PetscLogEventEnd(log_->boundaryTerms, 0, 0, 0, 0));
    if (J) {
      PetscCall(MatAssemblyBegin(J, MAT_FINAL_ASSEMBLY));
      PetscCall(MatAssemblyEnd(J, MAT_FINAL_ASSEMBLY));
    }
  }
  if (r) {
    PetscCall(VecZeroEntries(r));
    PetscCall(DMLocalToGlobal(disc_->dm, fLoc_, ADD_VALUES, r));
  }
  PetscCall(PetscLogEventEnd(reference ? log_->refAssembly : log_->cellAssembly, 0, 0, 0, 0));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::ComputeJacobian(Mat J, const std::vector<char> *cells) { return AssembleTerms(J, NULL, referenceAssembly_, cells); }

PetscErrorCode StepSystem::ComputeResidual(Vec r, const std::vector<char> *cells) { return AssembleTerms(NULL, r, referenceAssembly_, cells); }

// The cell assembler with the modules of -fluid_model and -wall_model on the fluid and wall cells
PetscErrorCode StepSystem::SetupCellAssembler(Discretization &disc)
{
  MPI_Comm                  comm     = PetscObjectComm((PetscObject)disc.dm.get());
  const bool                axi = ph_.axisymmetric;
  char                      fluid[64], wall[64];
  std::vector<VolumeModule> modules(2);
  std::vector<PetscInt>     moduleOf;
  PetscInt                  cStart, cEnd;
  PetscFunctionBeginUser;
  const bool                membrane = ph_.membrane();
  PetscCall(PetscStrncpy(fluid, axi ? "ale_navier_stokes_axisymmetric" : "ale_navier_stokes", sizeof(fluid)));
  PetscCall(PetscStrncpy(wall, !ph_.wall_model.empty() && !membrane ? ph_.wall_model.c_str() : axi ? "linear_elastic_axisymmetric" : "linear_elastic", sizeof(wall)));
  PetscCall(ReadAssemblyKind(comm, &referenceAssembly_));
  PetscOptionsBegin(comm, NULL, "Step assembly", "ifsi");
  PetscCall(PetscOptionsString("-fluid_model", "physics module of the fluid cells", "", fluid, fluid, sizeof(fluid), NULL));
  PetscOptionsEnd();
  PetscCheck(!referenceAssembly_ || (std::string(fluid).rfind("ale_navier_stokes", 0) == 0 && std::string(wall).rfind("linear_elastic", 0) == 0), comm, PETSC_ERR_USER_INPUT,
             "-assembly petscfe has the default modules only (ale_navier_stokes, linear_elastic and their axisymmetric forms)");
  PetscCall(GetVolumeModule(comm, fluid, &modules[0]));
  PetscCall(GetVolumeModule(comm, wall, &modules[1])); // (the membrane has no wall cells: the module is not used)
  if (ph_.wall_geometric) modules[1].auxGradients |= 1u << kernels::AUX_D; // σ* = E S_s(d*)
  for (const VolumeModule &m : modules)
    PetscCheck(m.axisymmetric == axi, comm, PETSC_ERR_USER_INPUT, "physics module '%s' is %s, the problem %s (-axisymmetric)", m.name.c_str(), m.axisymmetric ? "axisymmetric" : "plane", axi ? "axisymmetric" : "plane");
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscInt vf, vw;
    PetscCall(DMLabelGetValue(disc.fluid.label, c, &vf));
    vw = -1;
    if (disc.wall.label) PetscCall(DMLabelGetValue(disc.wall.label, c, &vw));
    PetscCheck(vf == disc.fluid.value || vw == disc.wall.value, PETSC_COMM_SELF, PETSC_ERR_USER_INPUT, "cell %d is in neither the fluid nor the wall group", (int)c);
    moduleOf.push_back(vf == disc.fluid.value ? 0 : 1);
  }
  PetscCall(cells_.Setup(disc.dm, disc.dmAux, std::move(modules), std::move(moduleOf)));
  // the natural boundaries' face terms, each skipped when the constants it is proportional to
  // are zero (kernels/fsi.hpp): an open boundary's load and stabilisation (C_BASE, its pressure
  // scale and unit normal load), the tissue support (k_s, c_s), the membrane (C_BASE, E, E_v)
  std::map<std::string, std::vector<PetscInt>> gates;
  for (const PressureBC &pb : disc.bcs.pressure) gates[pb.name] = {kernels::C_BASE, kernels::C_PSCALE0 + pb.slot, kernels::C_NLOAD0 + pb.slot};
  gates[kTissueBoundary]   = {kernels::C_KS, kernels::C_CS};
  gates[kMembraneBoundary] = {kernels::C_BASE, kernels::C_EW, kernels::C_EV};
  PetscCall(cells_.SetupFaces(disc.dm, disc.dmAux, gates));
  PetscFunctionReturn(0);
}

// -axisymmetric: a 2D mesh of the half plane r = y ≥ 0 (the axis is its boundary y = 0)
static PetscErrorCode CheckAxisymmetricMesh(const Discretization &disc)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)disc.dm.get());
  Vec       coords;
  PetscReal ymin, ymax;
  PetscFunctionBeginUser;
  PetscCheck(disc.dim == 2, comm, PETSC_ERR_USER_INPUT, "-axisymmetric needs a 2D (z, r) mesh (this one is %dD)", (int)disc.dim);
  PetscCall(DMGetCoordinates(disc.dm, &coords));
  PetscCall(VecStrideMin(coords, 1, NULL, &ymin));
  PetscCall(VecStrideMax(coords, 1, NULL, &ymax));
  PetscCheck(ymin >= -1e-10 * std::max(ymax, (PetscReal)1.0), comm, PETSC_ERR_USER_INPUT, "-axisymmetric: the mesh reaches y = %g < 0 (y is the radius r; the axis is y = 0)", (double)ymin);
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetupCommon(Discretization &disc, const Physics &ph)
{
  PetscFunctionBeginUser;
  disc_ = &disc;
  ph_   = ph;
  if (ph.axisymmetric) PetscCall(CheckAxisymmetricMesh(disc));
  PetscCall(SetupCellAssembler(disc));
  PetscCall(GetLogStages(&log_));
  PetscCall(DMCreateMatrix(disc.dm, M0_.out()));
  flux_.resize(pieces_.size());
  for (size_t i = 0; i < pieces_.size(); ++i)
    if (IsFlux(i)) PetscCall(SetupFlux(flux_[i], pieces_[i].fluxSlot));
  for (const PressureBC &pb : disc.bcs.pressure)
    if (pb.absorbing || pb.rcr >= 0) PetscCall(SetupAbsorbing(pb));
  rcrFlux_.assign(disc.bcs.numRcr, 0.0);
  {
    std::vector<const Flux *> blocks;
    for (size_t i = 0; i < pieces_.size(); ++i)
      if (IsFlux(i)) blocks.push_back(&flux_[i]);
    for (const Absorbing &ab : absorbing_) blocks.push_back(&ab.fx);
    if (!blocks.empty()) PetscCall(AddDenseBlocks(blocks));
  }
  for (Absorbing &ab : absorbing_) PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, ab.M.out())); // (after every dense block)
  PetscCall(DMCreateLocalVector(disc.dm, xbcLoc_.out()));
  PetscCall(VecDuplicate(xbcLoc_, fLoc_.out()));
  PetscCall(DMCreateGlobalVector(disc.dm, r0_.out()));
  PetscCall(VecDuplicate(r0_, rhs_.out()));
  PetscCall(VecDuplicate(r0_, tmp_.out()));
  bool anyFlux = !absorbing_.empty();
  for (size_t i = 0; i < pieces_.size(); ++i) anyFlux = anyFlux || IsFlux(i);
  if (anyFlux) { // AddFluxResidual's work vectors (it runs twice per step and parameter in the sensitivities)
    PetscCall(VecDuplicate(r0_, fluxB_.out()));
    PetscCall(VecDuplicate(r0_, fluxW_.out()));
  }
  PetscCall(VecZeroEntries(xbcLoc_));
  PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, M_.out()));
  PetscCall(MatSetOption(M0_, MAT_NEW_NONZERO_LOCATION_ERR, PETSC_TRUE));
  PetscCall(CreateDirectSolver(PetscObjectComm((PetscObject)disc.dm.get()), "fwd_", ksp_.out()));
  // the DM gives -fwd_pc_type fieldsplit its fields (velocity, pressure) by name; inactive: the
  // operators are ours, not computed through the DM
  PetscCall(KSPSetDM(ksp_, disc.dm));
  PetscCall(KSPSetDMActive(ksp_, PETSC_FALSE));
  PetscOptionsBegin(PetscObjectComm((PetscObject)disc.dm.get()), NULL, "Step solver", "ifsi");
  PetscCall(PetscOptionsReal("-fwd_wall_refactor_growth", "iterative step solver: keep the wall split's LU across solves, refreshed when the outer iterations exceed this factor times those after the last refresh (0: refactor every solve)", "", wallGrowth_, &wallGrowth_, NULL));
  PetscCall(PetscOptionsReal("-fwd_sens_rtol", "iterative step solver: relative tolerance of the sensitivity and tangent solves (0: the state solve's -fwd_ksp_rtol)", "", sensRtol_, &sensRtol_, NULL));
  {
    static const char *const guesses[] = {"zero", "previous", "extrapolated"};
    PetscInt                 g         = (PetscInt)stateGuess_;
    PetscCall(PetscOptionsEList("-fwd_initial_guess", "iterative step solver: the state solve's initial guess (zero: the KSP's own -fwd_ksp_initial_guess_nonzero; previous: the last step's state; extrapolated: 2 w^n - w^{n-1})", "", guesses, 3, guesses[g], &g, NULL));
    stateGuess_ = (Guess)g, g = (PetscInt)sensGuess_;
    PetscCall(PetscOptionsEList("-fwd_sens_initial_guess", "iterative step solver: each sensitivity and tangent solve's initial guess (zero, previous: the last step's, extrapolated from the last two)", "", guesses, 3, guesses[g], &g, NULL));
    sensGuess_ = (Guess)g;
    static const char *const diffs[] = {"central", "forward"};
    PetscInt                 d       = dsfForward_ ? 1 : 0;
    PetscCall(PetscOptionsEList("-fwd_sens_dsf_difference", "forward sensitivities: D_sF (the residual along each sensitivity's motion of the aux fields) by central differences, or forward ones from one shared residual (n + 1 assemblies per step, not 2n)", "", diffs, 2, diffs[d], &d, NULL));
    dsfForward_ = d == 1;
  }
  PetscOptionsEnd();
  PetscCheck(sensRtol_ >= 0 && sensRtol_ < 1, PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_USER_INPUT, "-fwd_sens_rtol must lie in [0, 1) (0: the state's tolerance)");
  PetscCheck(wallGrowth_ == 0 || wallGrowth_ >= 1, PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_USER_INPUT, "-fwd_wall_refactor_growth must be 0 (off) or >= 1");
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetupCells(Discretization &disc, const Physics &ph, PetscInt n, std::vector<PetscInt> cellIndex)
{
  PetscFunctionBeginUser;
  PetscCall(SetupCommon(disc, ph));
  nCells_    = n;
  cellIndex_ = std::move(cellIndex);
  PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, ME_.out()));
  PetscCall(MatSetOption(ME_, MAT_NEW_NONZERO_LOCATION_ERR, PETSC_TRUE));
  PetscCall(VecDuplicate(r0_, rE_.out()));
  PetscCall(VecDuplicate(xbcLoc_, wTmpLoc_.out()));
  PetscCall(VecDuplicate(xbcLoc_, lamLoc_.out()));
  // the element loop's DM: the velocity's PetscFE (same basis and quadrature as the assembly)
  // three times, no constraints, the unit-stiffness wall work as objective of field 0
  PetscObject fe;
  PetscDS     ds;
  PetscCall(DMGetField(disc.dm, 0, NULL, &fe));
  PetscCall(DMClone(disc.dm, dmPair_.out()));
  PetscCall(DMClearDS(dmPair_));
  PetscCall(DMClearFields(dmPair_));
  for (PetscInt f = 0; f < 3; ++f) PetscCall(DMSetField(dmPair_, f, NULL, fe));
  PetscCall(DMCreateDS(dmPair_));
  PetscCall(DMGetDS(dmPair_, &ds));
  PetscCall(PetscDSSetObjective(ds, 0, kernels::wall_unit_work));
  PetscCall(DMCreateLocalVector(dmPair_, pairLoc_.out()));
  PetscCall(DMCreateGlobalVector(dmPair_, pairGlob_.out()));
  PetscCall(VecZeroEntries(pairLoc_));
  {
    PetscSection sec;
    PetscInt     pStart, pEnd, cStart, cEnd;
    PetscCall(DMClone(disc.dm, dmCell_.out()));
    PetscCall(DMPlexGetChart(dmCell_, &pStart, &pEnd));
    PetscCall(DMPlexGetHeightStratum(dmCell_, 0, &cStart, &cEnd));
    PetscCall(PetscSectionCreate(PETSC_COMM_SELF, &sec));
    PetscCall(PetscSectionSetChart(sec, pStart, pEnd));
    for (PetscInt c = cStart; c < cEnd; ++c) PetscCall(PetscSectionSetDof(sec, c, 3)); // one value per field of dmPair
    PetscCall(PetscSectionSetUp(sec));
    PetscCall(DMSetLocalSection(dmCell_, sec));
    PetscCall(PetscSectionDestroy(&sec));
    PetscCall(DMCreateLocalVector(dmCell_, cellLoc_.out()));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetPiece(size_t i, PetscReal t)
{
  PetscFunctionBeginUser;
  if (pieces_[i].map) PetscCall(WriteStiffnessMap(mapValues_[i]));
  PetscCall(SetConstants(0.0, t, {{pieces_[i].weight, 1.0}}));
  PetscFunctionReturn(0);
}

// The stiffness maps φ_i never change: each is evaluated once (its cell values at the AUX_E
// offsets) and written from there
PetscErrorCode StepSystem::CacheStiffnessMaps()
{
  PetscSection       s;
  PetscInt           cStart, cEnd;
  const PetscScalar *a;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(disc_->dmAux, &s));
  PetscCall(DMPlexGetHeightStratum(disc_->dmAux, 0, &cStart, &cEnd));
  eOffsets_.resize(cEnd - cStart);
  for (PetscInt c = cStart; c < cEnd; ++c) PetscCall(PetscSectionGetFieldOffset(s, c, kernels::AUX_E, &eOffsets_[c - cStart]));
  mapValues_.assign(pieces_.size(), {});
  support_.assign(pieces_.size(), {});
  for (size_t i = 0; i < pieces_.size(); ++i) {
    if (!pieces_[i].map) continue;
    PetscCall(pieces_[i].map(*disc_));
    PetscCall(VecGetArrayRead(disc_->auxLoc, &a));
    for (PetscInt off : eOffsets_) mapValues_[i].push_back(PetscRealPart(a[off]));
    PetscCall(VecRestoreArrayRead(disc_->auxLoc, &a));
    // with C_BASE = 0 and only C_EW set, every volume term is E·φ_i·(...): zero where φ_i is
    for (PetscReal v : mapValues_[i]) support_[i].push_back(v != 0.0);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::WriteStiffnessMap(const std::vector<PetscReal> &e)
{
  PetscScalar *a;
  PetscFunctionBeginUser;
  PetscCall(VecGetArray(disc_->auxLoc, &a));
  for (size_t c = 0; c < eOffsets_.size(); ++c) a[eOffsets_[c]] = e[c];
  PetscCall(VecRestoreArray(disc_->auxLoc, &a));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetCombined(const std::vector<PetscReal> &theta, PetscReal t)
{
  std::vector<std::pair<int, PetscReal>> w{{kernels::C_EW, 1.0}}; // the map holds Σ θ_i φ_i
  PetscFunctionBeginUser;
  if (cellwise()) PetscCall(SetCellStiffness(theta));
  else {
    PetscCall(SetCombinedStiffness(theta));
    for (size_t i = 0; i < pieces_.size(); ++i)
      if (!pieces_[i].map && !IsFlux(i)) w.push_back({pieces_[i].weight, theta[i]});
  }
  PetscCall(SetConstants(1.0, t, w));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetCombinedStiffness(const std::vector<PetscReal> &theta)
{
  std::vector<PetscReal> e(eOffsets_.size(), 0.0);
  PetscFunctionBeginUser;
  for (size_t i = 0; i < pieces_.size(); ++i) {
    if (!pieces_[i].map) continue;
    const std::vector<PetscReal> &phi = mapValues_[i];
    for (size_t c = 0; c < e.size(); ++c) e[c] += theta[i] * phi[c];
  }
  PetscCall(WriteStiffnessMap(e));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetCellStiffness(const std::vector<PetscReal> &theta)
{
  PetscSection s;
  PetscScalar *a;
  PetscInt     cStart, cEnd;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(disc_->dmAux, &s));
  PetscCall(DMPlexGetHeightStratum(disc_->dmAux, 0, &cStart, &cEnd));
  PetscCall(VecGetArray(disc_->auxLoc, &a));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscInt off;
    PetscCall(PetscSectionGetFieldOffset(s, c, kernels::AUX_E, &off));
    const PetscInt i = cellIndex_[c - cStart];
    a[off]           = i >= 0 ? theta[i] : 0.0;
  }
  PetscCall(VecRestoreArray(disc_->auxLoc, &a));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::ParameterDerivative(PetscInt i, Vec w, Vec out) const
{
  PetscFunctionBeginUser;
  PetscCheck(!cellwise(), PETSC_COMM_SELF, PETSC_ERR_SUP, "a cell-wise field has no affine pieces");
  PetscCall(MatMult(Mi_[i], w, out));
  PetscCall(VecScale(out, MiScale(i)));
  PetscCall(VecAXPY(out, 1.0, ri_[i]));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::ParameterGradient(Vec w, Vec lambda, std::vector<PetscReal> &p)
{
  PetscFunctionBeginUser;
  p.assign(numParameters(), 0.0);
  if (!cellwise()) {
    for (PetscInt i = 0; i < numParameters(); ++i) {
      PetscScalar v;
      PetscCall(ParameterDerivative(i, w, tmp_));
      PetscCall(VecDot(lambda, tmp_, &v));
      p[i] = PetscRealPart(v);
    }
    PetscFunctionReturn(0);
  }
  // fields of the element loop: η^n (from the aux vector), w with its boundary values, λ with
  // zeros on constrained dofs (the global system has no rows there)
  PetscCall(ToLocal(w, wTmpLoc_));
  PetscCall(VecZeroEntries(lamLoc_));
  PetscCall(DMGlobalToLocal(disc_->dm, lambda, INSERT_VALUES, lamLoc_));
  PetscCall(CopyFieldLocal(disc_->dmAux, disc_->auxLoc, kernels::AUX_ETA, dmPair_, pairLoc_, 0));
  PetscCall(CopyFieldLocal(disc_->dm, wTmpLoc_, 0, dmPair_, pairLoc_, 1));
  PetscCall(CopyFieldLocal(disc_->dm, lamLoc_, 0, dmPair_, pairLoc_, 2));
  PetscCall(DMLocalToGlobal(dmPair_, pairLoc_, INSERT_VALUES, pairGlob_));
  {
    PetscDS            ds, dsPair;
    PetscInt           nc;
    const PetscScalar *c;
    PetscCall(SetConstants(0.0, tNext_, {{kernels::C_EW, 1.0}}));
    PetscCall(DMGetDS(disc_->dm, &ds));
    PetscCall(PetscDSGetConstants(ds, &nc, &c));
    PetscCall(DMGetDS(dmPair_, &dsPair));
    PetscCall(PetscDSSetConstants(dsPair, nc, const_cast<PetscScalar *>(c)));
  }
  PetscCall(VecZeroEntries(cellLoc_));
  PetscCall(DMPlexComputeCellwiseIntegralFEM(dmPair_, pairGlob_, cellLoc_, NULL));
  {
    PetscSection       s;
    const PetscScalar *v;
    PetscInt           cStart, cEnd;
    PetscCall(DMGetLocalSection(dmCell_, &s));
    PetscCall(DMPlexGetHeightStratum(dmCell_, 0, &cStart, &cEnd));
    PetscCall(VecGetArrayRead(cellLoc_, &v));
    for (PetscInt c = cStart; c < cEnd; ++c) {
      const PetscInt i = cellIndex_[c - cStart];
      PetscInt       off;
      if (i < 0) continue;
      PetscCall(PetscSectionGetOffset(s, c, &off));
      p[i] += PetscRealPart(v[off]);
    }
    PetscCall(VecRestoreArrayRead(cellLoc_, &v));
  }
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, p.data(), (int)p.size(), MPIU_REAL, MPI_SUM, PetscObjectComm((PetscObject)w)));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::Setup(Discretization &disc, const Physics &ph, std::vector<AffinePiece> pieces)
{
  PetscFunctionBeginUser;
  pieces_ = std::move(pieces);
  for (size_t i = 0; i < pieces_.size(); ++i) {
    PetscCheck(pieces_[i].map || pieces_[i].weight != kernels::C_EW, PETSC_COMM_SELF, PETSC_ERR_PLIB, "a stiffness piece needs its map");
    for (size_t j = 0; j < i; ++j) // SetCombined adds the weights: one parameter per effect weight
      PetscCheck(pieces_[i].map || pieces_[j].weight != pieces_[i].weight, PETSC_COMM_SELF, PETSC_ERR_PLIB, "two parameters share the kernel weight %d", pieces_[i].weight);
  }
  PetscCall(SetupCommon(disc, ph));
  PetscCall(CacheStiffnessMaps());
  // A piece with a support (a stiffness map: E over the wall, a region, a patch) holds only the
  // entries its assembly inserts, a subset of M0's pattern: memory in proportion to its cells, not
  // one full matrix per parameter (48 patches on a 3D mesh). The others (effects acting through
  // surfaces or the whole domain, flux pieces, the PetscFE reference assembly, which inserts
  // everywhere) duplicate DMCreateMatrix's closure pattern, which they share exactly.
  Mi_.resize(pieces_.size());
  ri_.resize(pieces_.size());
  compact_.assign(pieces_.size(), 0);
  for (size_t i = 0; i < pieces_.size(); ++i) {
    PetscCall(VecDuplicate(r0_, ri_[i].out()));
    compact_[i] = !IsFlux(i) && Support(i) && !referenceAssembly_;
    if (!compact_[i]) {
      PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, Mi_[i].out()));
      PetscCall(MatSetOption(Mi_[i], MAT_NEW_NONZERO_LOCATION_ERR, PETSC_TRUE));
    }
    if (IsFlux(i)) continue; // b bᵀ on the step's geometry: Assemble
    PetscCall(SetPiece(i, ph_.dt)); // the first step's constants: C_DT = Δt (a0 = 1), as MiScale assumes
    if (compact_[i]) PetscCall(CreateCompactPiece(i, Mi_[i].out()));
    PetscCall(ComputeJacobian(Mi_[i], Support(i)));
    MatInfo a, b;
    PetscCall(MatGetInfo(M0_, MAT_GLOBAL_SUM, &a));
    PetscCall(MatGetInfo(Mi_[i], MAT_GLOBAL_SUM, &b));
    PetscCheck(compact_[i] ? b.nz_used <= a.nz_used : a.nz_used == b.nz_used, PetscObjectComm((PetscObject)M0_.get()), PETSC_ERR_PLIB, "affine pieces do not share the pattern (%g vs %g nonzeros)", a.nz_used, b.nz_used);
  }
  PetscCall(MapCompactPieces());
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::Assemble(PetscReal tNext)
{
  PetscFunctionBeginUser;
  tNext_ = tNext;
  // M_i is linear in C_DT = Δt/a0 and was assembled with a0 = 1: scale it to this step's a0
  miScale_ = 1.0 / ph_.StepBdf(StepOf(tNext)).a0;
  PetscCall(VecZeroEntries(xbcLoc_));
  PetscCall(DMPlexInsertBoundaryValues(disc_->dm, PETSC_TRUE, xbcLoc_, tNext, NULL, NULL, NULL));
  PetscCall(SetConstants(1.0, tNext, {}));
  PetscCall(InStage(&LogStages::assembly, [&]() { return AssembleTerms(M0_, r0_, referenceAssembly_); })); // Jacobian and residual in one pass
  for (Absorbing &ab : absorbing_) { // M0 += Z b bᵀ (no part at the essential-BC values, as for a flux piece)
    // a Windkessel's Z depends on the step's BDF coefficient: Z = s (R_p + α(Δt/a0)), s the flux's scale
    ab.Zstep = ab.wk ? ab.fluxScale * ab.wk->Impedance(ph_.dt / ph_.StepBdf(StepOf(tNext)).a0) : ab.Z;
    PetscCall(AssembleFlux(ab.slot, ab.fx.b));
    PetscCall(SetFluxMatrix(ab.fx, ab.M));
    PetscCall(MatAXPY(M0_, ab.Zstep, ab.M, SAME_NONZERO_PATTERN));
  }
  PetscCall(InStage(&LogStages::pieces, [&]() -> PetscErrorCode {
    for (size_t i = 0; i < pieces_.size(); ++i) { // (none for a cell-wise field: assembled per solve)
      if (IsFlux(i)) { // F_i = b (bᵀ w): no part at the essential-BC values (zero on the boundary's free dofs)
        PetscCall(AssembleFlux(pieces_[i].fluxSlot, flux_[i].b));
        PetscCall(SetFluxMatrix(flux_[i], Mi_[i]));
        PetscCall(VecZeroEntries(ri_[i]));
        continue;
      }
      PetscCall(SetPiece(i, tNext));
      if (ph_.wall_geometric && pieces_[i].weight == kernels::C_EW) {
        // the geometric stiffness is an E piece's and moves with the state: M_i re-assembled
        // with r_i (one pass), kept at C_DT = Δt as MiScale assumes (M_i is linear in C_DT)
        PetscCall(AssembleTerms(Mi_[i], ri_[i], referenceAssembly_, Support(i)));
        if (miScale_ != 1.0) PetscCall(MatScale(Mi_[i], 1.0 / miScale_));
        continue;
      }
      PetscCall(ComputeResidual(ri_[i], Support(i)));
    }
    return PetscErrorCode(0);
  }));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::AssemblyDifference(PetscReal *matErr, PetscReal *vecErr)
{
  MatHandle A, B;
  VecHandle a, b;
  PetscFunctionBeginUser;
  PetscCheck(!cellwise(), PETSC_COMM_SELF, PETSC_ERR_SUP, "-check_assembly needs the affine pieces");
  PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, A.out()));
  PetscCall(MatDuplicate(M0_, MAT_DO_NOT_COPY_VALUES, B.out()));
  PetscCall(VecDuplicate(r0_, a.out()));
  PetscCall(VecDuplicate(r0_, b.out()));
  *matErr = *vecErr = 0;
  // ‖fast − reference‖ / ‖reference‖ (Frobenius, 2-norm) of what the current constants give
  auto compare = [&](bool withMatrix, const std::vector<char> *cells) -> PetscErrorCode { // cells: the piece's support (the reference: every cell)
    PetscReal nd, nr;
    PetscCall(AssembleTerms(withMatrix ? A.get() : NULL, a, false, cells));
    PetscCall(AssembleTerms(withMatrix ? B.get() : NULL, b, true));
    if (withMatrix) {
      PetscReal rel;
      PetscCall(RelativeDifference(A, B, &rel));
      *matErr = std::max(*matErr, rel);
    }
    PetscCall(VecNorm(b, NORM_2, &nr));
    PetscCall(VecAXPY(a, -1.0, b));
    PetscCall(VecNorm(a, NORM_2, &nd));
    *vecErr = std::max(*vecErr, nr > 0 ? nd / nr : nd);
    return 0;
  };
  PetscCall(SetConstants(1.0, tNext_, {}));
  PetscCall(compare(true, nullptr)); // M0, r0
  for (size_t i = 0; i < pieces_.size(); ++i) {
    if (IsFlux(i)) PetscCall(SetConstants(0.0, tNext_, {{kernels::C_NLOAD0 + pieces_[i].fluxSlot, 1.0}})); // b of the flux functional
    else PetscCall(SetPiece(i, tNext_));
    PetscCall(compare(!IsFlux(i), IsFlux(i) ? nullptr : Support(i))); // M_i (here at t^{n+1}: it does not depend on t), r_i
  }
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetGuess(Guess g, Vec x, Vec xPrev)
{
  PetscFunctionBeginUser;
  if (g == Guess::zero) PetscFunctionReturn(0); // (the KSP's own setting)
  if (g == Guess::extrapolated && xPrev) PetscCall(VecAXPBY(x, -1.0, 2.0, xPrev)); // x := 2x − xPrev
  PetscCall(KSPSetInitialGuessNonzero(ksp_, PETSC_TRUE));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::Solve(const std::vector<PetscReal> &theta, Vec w, Vec wPrev)
{
  KSPConvergedReason reason;
  PetscReal          rn, en;
  PetscFunctionBeginUser;
  PetscCall(InStage(&LogStages::solve, [&]() -> PetscErrorCode {
    PetscCheck((PetscInt)theta.size() == numParameters(), PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ, "expected %d parameters", (int)numParameters());
    PetscCall(MatCopy(M0_, M_, SAME_NONZERO_PATTERN));
    PetscCall(VecCopy(r0_, rhs_));
    if (cellwise()) { // M_E(θ), r_E(θ) with the stiffness map e = θ
      PetscCall(SetCellStiffness(theta));
      PetscCall(SetConstants(0.0, tNext_, {{kernels::C_EW, 1.0}}));
      PetscCall(ComputeJacobian(ME_));
      PetscCall(ComputeResidual(rE_));
      PetscCall(MatAXPY(M_, 1.0, ME_, SAME_NONZERO_PATTERN));
      PetscCall(VecAXPY(rhs_, 1.0, rE_));
    }
    for (size_t i = 0; i < pieces_.size(); ++i) {
      if (theta[i] == 0.0) continue; // (most stiffness patches, most of the time)
      PetscCall(AddPiece(i, MiScale(i) * theta[i]));
      PetscCall(VecAXPY(rhs_, theta[i], ri_[i]));
    }
    PetscCall(VecScale(rhs_, -1.0));
    PetscCall(KSPSetOperators(ksp_, M_, M_));
    mtCurrent_ = false;
    if (!solverConfigured_) {
      PetscCall(ConfigureVelocitySplit(ksp_, *disc_));
      solverConfigured_ = true;
    }
    KSP       wallKsp = NULL;
    PetscReal dtNow   = 0;
    if (wallGrowth_ > 0) { // the wall's LU lagged: a preconditioner inside FGMRES, the answer is the same to the tolerance
      PetscDS            ds;
      PetscInt           nc;
      const PetscScalar *c;
      PetscCall(DMGetDS(disc_->dm, &ds));
      PetscCall(PetscDSGetConstants(ds, &nc, &c)); // this step's (Assemble set them)
      dtNow = PetscRealPart(c[kernels::C_DT]);
      PetscCall(GetWallSplitKSP(ksp_, &wallKsp));
      if (theta != wallTheta_ || dtNow != wallDt_) wallBaseIts_ = -1;
      if (wallKsp) PetscCall(KSPSetReusePreconditioner(wallKsp, wallBaseIts_ >= 0 ? PETSC_TRUE : PETSC_FALSE));
    }
    PetscBool direct, guess;
    PetscCall(PetscObjectTypeCompare((PetscObject)ksp_.get(), KSPPREONLY, &direct));
    PetscCall(KSPGetInitialGuessNonzero(ksp_, &guess));
    if (!direct) PetscCall(SetGuess(stateGuess_, w, wPrev));
    const PetscErrorCode err = KSPSolve(ksp_, rhs_, w);
    PetscCall(KSPSetInitialGuessNonzero(ksp_, guess));
    PetscCall(err);
    PetscCall(KSPGetConvergedReason(ksp_, &reason));
    PetscCheck(reason >= 0, PetscObjectComm((PetscObject)ksp_.get()), PETSC_ERR_NOT_CONVERGED, "step solve failed at t = %g: %s (see -fwd_ksp_converged_reason)", (double)tNext_, KSPConvergedReasons[reason]);
    PetscCall(KSPGetIterationNumber(ksp_, &lastIts_));
    if (wallKsp) {
      if (wallBaseIts_ < 0) wallBaseIts_ = lastIts_, wallTheta_ = theta, wallDt_ = dtNow; // this solve refactored
      else if (lastIts_ > wallGrowth_ * wallBaseIts_) wallBaseIts_ = -1;               // refresh at the next
    }
    PetscCall(MatMult(M_, w, tmp_));
    PetscCall(VecAXPY(tmp_, -1.0, rhs_));
    PetscCall(VecNorm(tmp_, NORM_2, &en));
    PetscCall(VecNorm(rhs_, NORM_2, &rn));
    lastRes_ = rn > 0 ? en / rn : en;
    PetscCheck(std::isfinite(lastRes_), PetscObjectComm((PetscObject)ksp_.get()), PETSC_ERR_FP, "step solve at t = %g produced a non-finite solution", (double)tNext_);
    return PetscErrorCode(0);
  }));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SolveSensitivity(Vec b, Vec s, const char *what, Vec sPrev)
{
  KSPConvergedReason reason;
  PetscBool          direct;
  PetscFunctionBeginUser;
  PetscCall(PetscObjectTypeCompare((PetscObject)ksp_.get(), KSPPREONLY, &direct));
  if (direct) PetscCall(KSPSolve(ksp_, b, s));
  else { // this solve's tolerance and guess, the state's restored after
    PetscReal rtol, atol, dtol;
    PetscInt  maxit;
    PetscBool guess;
    PetscCall(KSPGetTolerances(ksp_, &rtol, &atol, &dtol, &maxit));
    PetscCall(KSPGetInitialGuessNonzero(ksp_, &guess));
    PetscCall(KSPSetTolerances(ksp_, sensRtol_ > 0 ? sensRtol_ : rtol, atol, dtol, maxit));
    PetscCall(KSPSetInitialGuessNonzero(ksp_, PETSC_FALSE));
    PetscCall(SetGuess(sensGuess_, s, sPrev));
    const PetscErrorCode err = KSPSolve(ksp_, b, s); // (the state's settings back even on an error)
    PetscCall(KSPSetTolerances(ksp_, rtol, atol, dtol, maxit));
    PetscCall(KSPSetInitialGuessNonzero(ksp_, guess));
    PetscCall(err);
  }
  PetscCall(KSPGetConvergedReason(ksp_, &reason));
  PetscCheck(reason >= 0, PetscObjectComm((PetscObject)ksp_.get()), PETSC_ERR_NOT_CONVERGED, "%s solve failed at t = %g: %s (see -fwd_ksp_converged_reason)", what, (double)tNext_, KSPConvergedReasons[reason]);
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SolveTranspose(Vec b, Vec x)
{
  KSPConvergedReason reason;
  PetscBool          explicitT;
  KSP                ksp = ksp_;
  PetscFunctionBeginUser;
  PetscCall(SolverNeedsExplicitTranspose(ksp_, &explicitT));
  if (!explicitT) PetscCall(KSPSolveTranspose(ksp_, b, x));
  else {
    // Mᵀ assembled and solved forward by a second solver with the same options (the fieldsplit
    // of Mᵀ has the same blocks, transposed); Mᵀ is rebuilt when M has changed since
    if (!kspT_) {
      PetscCall(MatTranspose(M_, MAT_INITIAL_MATRIX, Mt_.out()));
      PetscCall(CreateDirectSolver(PetscObjectComm((PetscObject)ksp_.get()), "fwd_", kspT_.out()));
      PetscCall(KSPSetDM(kspT_, disc_->dm));
      PetscCall(KSPSetDMActive(kspT_, PETSC_FALSE));
      PetscCall(KSPSetOperators(kspT_, Mt_, Mt_));
      PetscCall(ConfigureVelocitySplit(kspT_, *disc_));
    } else if (!mtCurrent_) {
      Mat mt = Mt_; // reused in place
      PetscCall(MatTranspose(M_, MAT_REUSE_MATRIX, &mt));
      PetscCall(KSPSetOperators(kspT_, Mt_, Mt_));
    }
    mtCurrent_ = true;
    PetscCall(KSPSolve(kspT_, b, x));
    ksp = kspT_;
  }
  PetscCall(KSPGetConvergedReason(ksp, &reason));
  PetscCheck(reason >= 0, PetscObjectComm((PetscObject)ksp), PETSC_ERR_NOT_CONVERGED, "adjoint step solve failed at t = %g: %s (see -fwd_ksp_converged_reason)", (double)tNext_, KSPConvergedReasons[reason]);
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::Residual(const std::vector<PetscReal> &theta, Vec wLoc, Vec F)
{
  PetscFunctionBeginUser;
  PetscCheck((PetscInt)theta.size() == numParameters(), PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ, "expected %d parameters", (int)numParameters());
  PetscCall(VecCopy(wLoc, xbcLoc_));
  // one assembly: F is affine in the stiffness map and in the effect weights, so the map
  // E(x) = Σ θ_i φ_i with C_BASE = C_EW = 1 and each effect weight = its θ gives F_base + Σ θ_i F_i
  PetscCall(SetCombined(theta, tNext_));
  PetscCall(ComputeResidual(F));
  PetscCall(AddFluxResidual(theta, F)); // b re-assembled at the current aux geometry
  // back to the essential-BC values only (what Assemble left)
  PetscCall(VecZeroEntries(xbcLoc_));
  PetscCall(DMPlexInsertBoundaryValues(disc_->dm, PETSC_TRUE, xbcLoc_, tNext_, NULL, NULL, NULL));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::ConsistencyError(const std::vector<PetscReal> &theta, PetscReal *err)
{
  VecHandle   delta, Md, r1, r2, dLoc;
  RandomHandle rnd;
  PetscReal   nMd, nDiff;
  PetscFunctionBeginUser;
  PetscCheck(!cellwise(), PETSC_COMM_SELF, PETSC_ERR_SUP, "the consistency check needs the affine pieces");
  PetscCall(VecDuplicate(r0_, delta.out()));
  PetscCall(VecDuplicate(r0_, Md.out()));
  PetscCall(VecDuplicate(r0_, r1.out()));
  PetscCall(VecDuplicate(r0_, r2.out()));
  PetscCall(VecDuplicate(xbcLoc_, dLoc.out()));
  PetscCall(PetscRandomCreate(PetscObjectComm((PetscObject)r0_.get()), rnd.out()));
  PetscCall(PetscRandomSetSeed(rnd, 1234));
  PetscCall(PetscRandomSeed(rnd));
  PetscCall(VecSetRandom(delta, rnd));
  // M(θ) δ
  PetscCall(MatCopy(M0_, M_, SAME_NONZERO_PATTERN));
  for (size_t i = 0; i < theta.size(); ++i) PetscCall(AddPiece(i, MiScale(i) * theta[i]));
  PetscCall(MatMult(M_, delta, Md));
  // r(θ) at x_bc and at x_bc + δ (local δ has zero essential dofs)
  auto residual = [&](Vec out) {
    PetscFunctionBeginUser;
    PetscCall(VecZeroEntries(out));
    PetscCall(SetConstants(1.0, tNext_, {}));
    PetscCall(ComputeResidual(out));
    for (size_t i = 0; i < theta.size(); ++i) {
      if (IsFlux(i)) continue;
      PetscCall(SetPiece(i, tNext_));
      PetscCall(ComputeResidual(tmp_));
      PetscCall(VecAXPY(out, theta[i], tmp_));
    }
    PetscCall(AddFluxResidual(theta, out));
    PetscFunctionReturn(0);
  };
  PetscCall(residual(r1));
  PetscCall(VecZeroEntries(dLoc));
  PetscCall(DMGlobalToLocal(disc_->dm, delta, INSERT_VALUES, dLoc));
  PetscCall(VecAXPY(xbcLoc_, 1.0, dLoc));
  PetscCall(residual(r2));
  PetscCall(VecAXPY(xbcLoc_, -1.0, dLoc));
  PetscCall(VecAXPY(r2, -1.0, r1));
  PetscCall(VecAXPY(r2, -1.0, Md));
  PetscCall(VecNorm(r2, NORM_2, &nDiff));
  PetscCall(VecNorm(Md, NORM_2, &nMd));
  *err = nDiff / nMd;
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetupFlux(Flux &fx, int slot)
{
  MPI_Comm          comm = PetscObjectComm((PetscObject)disc_->dm.get());
  const PressureBC *pb   = nullptr;
  PetscSection      sec, gsec;
  PetscInt          rStart, rEnd;
  PetscFunctionBeginUser;
  for (const PressureBC &p : disc_->bcs.pressure)
    if (p.slot == slot) pb = &p;
  PetscCheck(pb, comm, PETSC_ERR_PLIB, "flux on an unknown open-boundary slot %d", slot);
  // the boundary's velocity dofs (field 0 of each face closure; constrained dofs are negative)
  PetscCall(DMGetLocalSection(disc_->dm, &sec));
  PetscCall(DMGetGlobalSection(disc_->dm, &gsec));
  std::vector<PetscInt> mine;
  PetscCall(ForEachLabelFace(disc_->dm, pb->label, [&](PetscInt f) -> PetscErrorCode {
    PetscInt nIdx, off[8] = {0}, *idx = NULL;
    PetscCall(DMPlexGetClosureIndices(disc_->dm, sec, gsec, f, PETSC_TRUE, &nIdx, &idx, off, NULL));
    for (PetscInt j = off[0]; j < off[1]; ++j)
      if (idx[j] >= 0) mine.push_back(idx[j]);
    PetscCall(DMPlexRestoreClosureIndices(disc_->dm, sec, gsec, f, PETSC_TRUE, &nIdx, &idx, off, NULL));
    return 0;
  }));
  {
    PetscCall(AllGatherConcat(comm, mine, fx.dofs));
    std::sort(fx.dofs.begin(), fx.dofs.end());
    fx.dofs.erase(std::unique(fx.dofs.begin(), fx.dofs.end()), fx.dofs.end());
  }
  PetscCheck(!fx.dofs.empty(), comm, PETSC_ERR_USER_INPUT, "boundary '%s' has no velocity dofs for the flux", pb->name.c_str());
  PetscCall(MatGetOwnershipRange(M0_, &rStart, &rEnd));
  fx.owned.clear();
  for (size_t k = 0; k < fx.dofs.size(); ++k)
    if (fx.dofs[k] >= rStart && fx.dofs[k] < rEnd) fx.owned.push_back((PetscInt)k);
  // b and its values at the dofs on every rank
  {
    ISHandle from;
    PetscCall(DMCreateGlobalVector(disc_->dm, fx.b.out()));
    PetscCall(VecCreateSeq(PETSC_COMM_SELF, (PetscInt)fx.dofs.size(), fx.bAll.out()));
    PetscCall(ISCreateGeneral(PETSC_COMM_SELF, (PetscInt)fx.dofs.size(), fx.dofs.data(), PETSC_COPY_VALUES, from.out()));
    PetscCall(VecScatterCreate(fx.b, from, fx.bAll, NULL, fx.toAll.out()));
  }
  PetscFunctionReturn(0);
}

namespace {

// a matrix of `type` shaped as `like`: its sizes, block sizes and local-to-global maps (no
// preallocation: a MATPREALLOCATOR's pattern, or MatPreallocatorPreallocate, gives it)
PetscErrorCode CreateShaped(Mat like, MatType type, Mat *A)
{
  PetscInt               m, n, mG, nG, rbs, cbs;
  ISLocalToGlobalMapping rmap, cmap;
  PetscFunctionBeginUser;
  PetscCall(MatGetLocalSize(like, &m, &n));
  PetscCall(MatGetSize(like, &mG, &nG));
  PetscCall(MatGetBlockSizes(like, &rbs, &cbs));
  PetscCall(MatGetLocalToGlobalMapping(like, &rmap, &cmap));
  PetscCall(MatCreate(PetscObjectComm((PetscObject)like), A));
  PetscCall(MatSetSizes(*A, m, n, mG, nG));
  PetscCall(MatSetBlockSizes(*A, rbs, cbs));
  PetscCall(MatSetType(*A, type));
  if (rmap && cmap) PetscCall(MatSetLocalToGlobalMapping(*A, rmap, cmap));
  PetscFunctionReturn(0);
}

// the diagonal and off-diagonal blocks of an AIJ matrix and the off-diagonal's global columns
// (a sequential matrix: itself, no off-diagonal); *d = NULL for other types
PetscErrorCode AijBlocks(Mat A, Mat *d, Mat *o, const PetscInt **garray)
{
  PetscBool seq, mpi;
  PetscFunctionBeginUser;
  *d = *o = NULL, *garray = NULL;
  PetscCall(PetscObjectTypeCompare((PetscObject)A, MATSEQAIJ, &seq));
  PetscCall(PetscObjectTypeCompare((PetscObject)A, MATMPIAIJ, &mpi));
  if (seq) *d = A;
  else if (mpi) PetscCall(MatMPIAIJGetSeqAIJ(A, d, o, garray));
  PetscFunctionReturn(0);
}

// for every value of block `sub` its position in block `full` (same rows; columns through the
// garrays when given: both sorted per row, sub's a subset of full's)
PetscErrorCode MapBlock(Mat sub, const PetscInt *gs, Mat full, const PetscInt *gf, std::vector<PetscInt> &map, bool *ok)
{
  const PetscInt *is, *js, *iF, *jF;
  PetscInt        n, nF;
  PetscBool       done, doneF;
  PetscFunctionBeginUser;
  PetscCall(MatGetRowIJ(sub, 0, PETSC_FALSE, PETSC_FALSE, &n, &is, &js, &done));
  PetscCall(MatGetRowIJ(full, 0, PETSC_FALSE, PETSC_FALSE, &nF, &iF, &jF, &doneF));
  *ok = done && doneF && n == nF;
  map.assign(is[n], -1);
  for (PetscInt r = 0; r < n && *ok; ++r)
    for (PetscInt e = is[r], k = iF[r]; e < is[r + 1] && *ok; ++e) {
      const PetscInt col = gs ? gs[js[e]] : js[e];
      while (k < iF[r + 1] && (gf ? gf[jF[k]] : jF[k]) < col) ++k;
      *ok  = k < iF[r + 1] && (gf ? gf[jF[k]] : jF[k]) == col; // (else not a subset: the caller falls back on MatAXPY)
      map[e] = k;
    }
  PetscCall(MatRestoreRowIJ(sub, 0, PETSC_FALSE, PETSC_FALSE, &n, &is, &js, &done));
  PetscCall(MatRestoreRowIJ(full, 0, PETSC_FALSE, PETSC_FALSE, &nF, &iF, &jF, &doneF));
  PetscFunctionReturn(0);
}

} // namespace

// M0 rebuilt with the dense blocks dofs × dofs of the flux boundaries in its pattern, preallocated
// (MATPREALLOCATOR: DMCreateMatrix's pattern plus the blocks). Inserting the blocks into the DM's
// matrix unpreallocated cost minutes in 3D (a carotid's outlets: 480 s of a 525 s set-up).
PetscErrorCode StepSystem::AddDenseBlocks(const std::vector<const Flux *> &blocks)
{
  MatHandle pre, M;
  MatType   type;
  PetscInt  rStart, rEnd;
  PetscFunctionBeginUser;
  PetscCall(MatGetType(M0_, &type));
  PetscCall(MatGetOwnershipRange(M0_, &rStart, &rEnd));
  PetscCall(CreateShaped(M0_, MATPREALLOCATOR, pre.out()));
  PetscCall(MatSetUp(pre));
  {
    std::vector<PetscScalar> zeros;
    for (PetscInt r = rStart; r < rEnd; ++r) {
      PetscInt           nc;
      const PetscInt    *cols;
      PetscCall(MatGetRow(M0_, r, &nc, &cols, NULL));
      if ((size_t)nc > zeros.size()) zeros.assign(nc, 0.0);
      PetscCall(MatSetValues(pre, 1, &r, nc, cols, zeros.data(), INSERT_VALUES));
      PetscCall(MatRestoreRow(M0_, r, &nc, &cols, NULL));
    }
    for (const Flux *fx : blocks) {
      if (fx->dofs.size() > zeros.size()) zeros.assign(fx->dofs.size(), 0.0);
      for (PetscInt k : fx->owned) PetscCall(MatSetValues(pre, 1, &fx->dofs[k], (PetscInt)fx->dofs.size(), fx->dofs.data(), zeros.data(), INSERT_VALUES));
    }
  }
  PetscCall(MatAssemblyBegin(pre, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(pre, MAT_FINAL_ASSEMBLY));
  PetscCall(CreateShaped(M0_, type, M.out()));
  PetscCall(MatPreallocatorPreallocate(pre, PETSC_TRUE, M)); // the pattern filled with zeros
  {
    DM dm;
    PetscCall(MatGetDM(M0_, &dm));
    if (dm) PetscCall(MatSetDM(M, dm));
  }
  M0_ = std::move(M);
  PetscFunctionReturn(0);
}

// M_i of piece i (its constants and map set) preallocated with exactly the entries its assembly
// inserts: the cell assembler's volume terms on its support, and its face terms, into a
// MATPREALLOCATOR, then a matrix of M0's type and layout from it (its values zero)
PetscErrorCode StepSystem::CreateCompactPiece(size_t i, Mat *Mi)
{
  MatHandle pre;
  MatType   type;
  PetscFunctionBeginUser;
  PetscCall(MatGetType(M0_, &type));
  PetscCall(CreateShaped(M0_, MATPREALLOCATOR, pre.out()));
  PetscCall(MatSetUp(pre));
  PetscCall(AssembleTerms(pre, NULL, false, Support(i)));
  PetscCall(CreateShaped(M0_, type, Mi));
  PetscCall(MatPreallocatorPreallocate(pre, PETSC_TRUE, *Mi));
  PetscCall(MatSetOption(*Mi, MAT_NEW_NONZERO_LOCATION_ERR, PETSC_TRUE));
  PetscFunctionReturn(0);
}

// each compact piece's values' positions in M_'s AIJ blocks, once (collective: a piece is added
// directly only if its map holds on every rank)
PetscErrorCode StepSystem::MapCompactPieces()
{
  PetscFunctionBeginUser;
  Mat             yd, yo;
  const PetscInt *gy;
  PetscCall(AijBlocks(M_, &yd, &yo, &gy));
  subset_.assign(pieces_.size(), SubsetMap());
  for (size_t i = 0; i < pieces_.size(); ++i) {
    if (!compact_[i]) continue;
    SubsetMap      &sm = subset_[i];
    Mat             xd, xo;
    const PetscInt *gx;
    bool            ok;
    PetscCall(AijBlocks(Mi_[i], &xd, &xo, &gx));
    ok = yd && xd && !yo == !xo;
    if (ok) PetscCall(MapBlock(xd, NULL, yd, NULL, sm.d, &ok));
    if (ok && xo) PetscCall(MapBlock(xo, gx, yo, gy, sm.o, &ok));
    PetscMPIInt mine = ok, all;
    PetscCallMPI(MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, PetscObjectComm((PetscObject)M_.get())));
    sm.direct = all != 0;
  }
  PetscFunctionReturn(0);
}

// M_ += α M_i. M_ was just copied from M0 (MatCopy: its state moved on, so the solver refactors):
// a compact piece's values are added into its AIJ arrays directly, with no assembly
PetscErrorCode StepSystem::AddPiece(size_t i, PetscScalar alpha)
{
  PetscFunctionBeginUser;
  if (!compact_[i]) {
    PetscCall(MatAXPY(M_, alpha, Mi_[i], SAME_NONZERO_PATTERN));
    PetscFunctionReturn(0);
  }
  if (!subset_[i].direct) {
    PetscCall(MatAXPY(M_, alpha, Mi_[i], SUBSET_NONZERO_PATTERN));
    PetscFunctionReturn(0);
  }
  Mat             yd, yo, xd, xo;
  const PetscInt *gy, *gx;
  PetscCall(AijBlocks(M_, &yd, &yo, &gy));
  PetscCall(AijBlocks(Mi_[i], &xd, &xo, &gx));
  auto add = [alpha](Mat y, Mat x, const std::vector<PetscInt> &map) {
    PetscScalar       *ya;
    const PetscScalar *xa;
    PetscFunctionBeginUser;
    PetscCall(MatSeqAIJGetArray(y, &ya));
    PetscCall(MatSeqAIJGetArrayRead(x, &xa));
    for (size_t k = 0; k < map.size(); ++k) ya[map[k]] += alpha * xa[k];
    PetscCall(MatSeqAIJRestoreArrayRead(x, &xa));
    PetscCall(MatSeqAIJRestoreArray(y, &ya));
    PetscFunctionReturn(0);
  };
  PetscCall(add(yd, xd, subset_[i].d));
  if (xo) PetscCall(add(yo, xo, subset_[i].o));
  PetscFunctionReturn(0);
}

// The characteristic impedance Z = ρ_f c/A of an absorbing section (docs/theory.md §2.6): A its
// area (r-weighted under -axisymmetric, as the flux), c the Moens–Korteweg speed of the wall at the
// section's radius R from -E, the wall thickness (-membrane_thickness) and ν (or the options
// -bc_<name>_wave_speed, -bc_<name>_impedance): c² = E h/(2 ρ_f R (1 − ν²)) (axisymmetric, 3D), the
// ring model's E h/(ρ_f R (1 − ν²)) in plane 2D (A is then the section's length, R half of it).
PetscErrorCode StepSystem::SetupAbsorbing(const PressureBC &pb)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)disc_->dm.get());
  PetscReal A = 0, Ag;
  PetscFunctionBeginUser;
  PetscCall(ForEachLabelFace(disc_->dm, pb.label, [&](PetscInt f) -> PetscErrorCode {
    PetscReal area, c[3] = {0, 0, 0};
    PetscCall(DMPlexComputeCellGeometryFVM(disc_->dm, f, &area, c, NULL));
    A += ph_.axisymmetric ? area * c[1] : area; // ∫ r dr: exact on a straight face
    return 0;
  }));
  PetscCall(MPIU_Allreduce(&A, &Ag, 1, MPIU_REAL, MPIU_SUM, comm));
  PetscCheck(Ag > 0, comm, PETSC_ERR_USER_INPUT, "%s boundary '%s' has no area", pb.rcr >= 0 ? "rcr" : "absorbing", pb.name.c_str());
  if (pb.rcr >= 0) { // a Windkessel: the resistance of each step from its parameters (Assemble)
    Absorbing ab;
    ab.slot      = pb.slot;
    ab.wk        = &pb.wk;
    ab.rcr       = pb.rcr;
    ab.fluxScale = ph_.axisymmetric ? 2 * PETSC_PI : 1.0; // Q = 2π ∫ u·n r dr: the flux functional has the weight r
    absorbing_.push_back(std::move(ab));
    PetscCall(SetupFlux(absorbing_.back().fx, pb.slot));
    PetscCall(PetscPrintf(comm, "ifsi: rcr boundary '%s': area %g, R_p = %g, C = %g, R_d = %g, P_d = %g, P_c(0) = %g (time constant R_d C = %g)\n", pb.name.c_str(), (double)(ph_.axisymmetric ? 2 * PETSC_PI * Ag : Ag),
                          (double)pb.wk.Rp, (double)pb.wk.C, (double)pb.wk.Rd, (double)pb.wk.Pd, (double)pb.wk.Pc0, (double)(pb.wk.Rd * pb.wk.C)));
    PetscFunctionReturn(0);
  }
  const PetscReal R = ph_.axisymmetric ? std::sqrt(2 * Ag) : disc_->dim == 3 ? std::sqrt(Ag / PETSC_PI) : 0.5 * Ag;
  const PetscReal h = ph_.membrane_thickness, nu = ph_.nu;
  const PetscReal c = pb.wave_speed > 0 ? pb.wave_speed : std::sqrt(ph_.E * h / ((disc_->dim == 2 && !ph_.axisymmetric ? 1.0 : 2.0) * ph_.rho_f * R * (1 - nu * nu)));
  Absorbing       ab;
  ab.slot = pb.slot;
  ab.Z    = pb.impedance >= 0 ? pb.impedance : ph_.rho_f * c / Ag;
  absorbing_.push_back(std::move(ab));
  PetscCall(SetupFlux(absorbing_.back().fx, pb.slot));
  PetscCall(PetscPrintf(comm, "ifsi: absorbing boundary '%s': area %g (R = %g), wave speed %g, impedance Z = %g%s\n", pb.name.c_str(), (double)Ag, (double)R, (double)c, (double)absorbing_.back().Z,
                        pb.impedance >= 0 ? " (given)" : ""));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::AssembleFlux(int slot, Vec b)
{
  PetscFunctionBeginUser;
  // the open-boundary kernel with only a unit normal load: f0 = ñ, so b_k = ∫ φ_k·ñ dS
  PetscCall(SetConstants(0.0, tNext_, {{kernels::C_NLOAD0 + slot, 1.0}}));
  PetscCall(ComputeResidual(b));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::SetFluxMatrix(Flux &fx, Mat M)
{
  const PetscScalar       *bv;
  std::vector<PetscScalar> row(fx.dofs.size());
  PetscFunctionBeginUser;
  PetscCall(VecScatterBegin(fx.toAll, fx.b, fx.bAll, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(VecScatterEnd(fx.toAll, fx.b, fx.bAll, INSERT_VALUES, SCATTER_FORWARD));
  PetscCall(MatZeroEntries(M));
  PetscCall(VecGetArrayRead(fx.bAll, &bv));
  for (PetscInt k : fx.owned) {
    for (size_t j = 0; j < fx.dofs.size(); ++j) row[j] = bv[k] * bv[j];
    PetscCall(MatSetValues(M, 1, &fx.dofs[k], (PetscInt)fx.dofs.size(), fx.dofs.data(), row.data(), INSERT_VALUES));
  }
  PetscCall(VecRestoreArrayRead(fx.bAll, &bv));
  PetscCall(MatAssemblyBegin(M, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(M, MAT_FINAL_ASSEMBLY));
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::AddFluxResidual(const std::vector<PetscReal> &theta, Vec F)
{
  bool any = false;
  // F += coef b (bᵀ w) for the flux functional b of open boundary `slot`
  auto add = [&](int slot, PetscReal coef, PetscScalar *flux) -> PetscErrorCode {
    PetscScalar Q;
    if (!any) PetscCall(DMLocalToGlobal(disc_->dm, xbcLoc_, INSERT_VALUES, fluxW_));
    PetscCall(AssembleFlux(slot, fluxB_));
    PetscCall(VecDot(fluxW_, fluxB_, &Q));
    PetscCall(VecAXPY(F, coef * Q, fluxB_));
    if (flux) *flux = Q;
    any = true;
    return PetscErrorCode(0);
  };
  PetscFunctionBeginUser;
  for (size_t i = 0; i < pieces_.size(); ++i)
    if (IsFlux(i)) PetscCall(add(pieces_[i].fluxSlot, theta[i], NULL));
  for (const Absorbing &ab : absorbing_) {
    PetscScalar Q;
    PetscCall(add(ab.slot, ab.Zstep, &Q));
    if (ab.rcr >= 0) rcrFlux_[ab.rcr] = ab.fluxScale * PetscRealPart(Q);
  }
  if (any) PetscCall(SetCombined(theta, tNext_)); // the constants the caller had
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::OutletFluxes(Vec w, std::vector<PetscReal> &Q) const
{
  PetscFunctionBeginUser;
  Q.assign(disc_->bcs.numRcr, 0.0);
  for (const Absorbing &ab : absorbing_) {
    PetscScalar q;
    if (ab.rcr < 0) continue;
    PetscCall(VecDot(w, ab.fx.b, &q));
    Q[ab.rcr] = ab.fluxScale * PetscRealPart(q);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode StepSystem::ToLocal(Vec w, Vec wLoc) const
{
  PetscFunctionBeginUser;
  PetscCall(VecZeroEntries(wLoc));
  PetscCall(DMGlobalToLocal(disc_->dm, w, INSERT_VALUES, wLoc));
  PetscCall(DMPlexInsertBoundaryValues(disc_->dm, PETSC_TRUE, wLoc, tNext_, NULL, NULL, NULL));
  PetscFunctionReturn(0);
}

} // namespace ifsi
