#include "ifsi/boundary.hpp"

#include <cmath>

#include "ifsi/options.hpp"

#include "ifsi/kernels/fsi.hpp"

#include <petscds.h>

#include <algorithm>
#include <array>
#include <sstream>
#include <utility>

namespace ifsi {

namespace {

PetscErrorCode VelocityValue(PetscInt dim, PetscReal time, const PetscReal x[], PetscInt Nc, PetscScalar *u, void *ctx)
{
  const auto *bc = static_cast<const VelocityBC *>(ctx);
  try { // no exception may unwind through PETSc's C code
    for (PetscInt c = 0; c < Nc; ++c) u[c] = bc->u[c](x[0], dim > 1 ? x[1] : 0.0, dim > 2 ? x[2] : 0.0, time);
  } catch (const std::exception &e) {
    return PetscError(PETSC_COMM_SELF, __LINE__, PETSC_FUNCTION_NAME, __FILE__, PETSC_ERR_USER_INPUT, PETSC_ERROR_INITIAL, "boundary '%s': %s", bc->name.c_str(), e.what());
  }
  return 0;
}

using BdKernel = void (*)(PetscInt, PetscInt, PetscInt, const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], PetscReal, const PetscReal[], const PetscReal[], PetscInt, const PetscScalar[], PetscScalar[]);

using BdJacKernel = void (*)(PetscInt, PetscInt, PetscInt, const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], PetscReal, PetscReal, const PetscReal[], const PetscReal[], PetscInt, const PetscScalar[], PetscScalar[]);

struct OpenBoundaryKernels {
  BdKernel    f0, f1;
  BdJacKernel g0, g3;
};

template <int... S>
constexpr std::array<OpenBoundaryKernels, sizeof...(S)> MakeSlots(std::integer_sequence<int, S...>)
{
  return {OpenBoundaryKernels{&kernels::f0_open_bd<S>, &kernels::f1_open_bd<S>, &kernels::g0_open_bd<S>, &kernels::g3_open_bd<S>}...};
}
constexpr auto kOpenBoundaryKernels = MakeSlots(std::make_integer_sequence<int, kernels::kMaxPressureSlots>{});

PetscErrorCode ParseExpression(MPI_Comm comm, const std::string &opt, const std::string &text, Expression *e)
{
  PetscFunctionBeginUser;
  try {
    *e = Expression::parse(text, opt);
  } catch (const std::exception &ex) {
    SETERRQ(comm, PETSC_ERR_USER_INPUT, "%s", ex.what());
  }
  PetscFunctionReturn(0);
}

} // namespace

// -<pre>rcr_Rp, _C, _Rd (required), _Pd, _Pc0 of a Windkessel outlet
static PetscErrorCode ReadWindkessel(MPI_Comm comm, const std::string &pre, Windkessel &wk)
{
  PetscFunctionBeginUser;
  struct Item {
    const char *key;
    PetscReal  *v;
    bool        required;
    const char *what;
  } items[] = {{"rcr_Rp", &wk.Rp, true, "the proximal resistance R_p"}, {"rcr_C", &wk.C, true, "the compliance C"}, {"rcr_Rd", &wk.Rd, true, "the distal resistance R_d"}, {"rcr_Pd", &wk.Pd, false, ""}};
  for (const Item &it : items) {
    PetscBool set;
    PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + it.key).c_str(), it.v, &set));
    PetscCheck(set || !it.required, comm, PETSC_ERR_USER_INPUT, "%s%s (%s) is required for an rcr boundary", pre.c_str(), it.key, it.what);
    PetscCheck(std::isfinite(*it.v), comm, PETSC_ERR_USER_INPUT, "%s%s must be finite", pre.c_str(), it.key);
  }
  PetscCheck(wk.Rp >= 0, comm, PETSC_ERR_USER_INPUT, "%srcr_Rp must be >= 0 (got %g)", pre.c_str(), (double)wk.Rp);
  PetscCheck(wk.C >= 0, comm, PETSC_ERR_USER_INPUT, "%srcr_C must be >= 0 (got %g)", pre.c_str(), (double)wk.C);
  PetscCheck(wk.Rd > 0, comm, PETSC_ERR_USER_INPUT, "%srcr_Rd must be positive (got %g)", pre.c_str(), (double)wk.Rd);
  PetscBool set;
  wk.Pc0 = wk.Pd;
  PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "rcr_Pc0").c_str(), &wk.Pc0, &set));
  PetscCheck(std::isfinite(wk.Pc0), comm, PETSC_ERR_USER_INPUT, "%srcr_Pc0 must be finite", pre.c_str());
  PetscFunctionReturn(0);
}

// -<pre>flow_file FILE [-<pre>flow_periodic] | -<pre>flow_value "expr(t)", -<pre>flow_scale s,
// -<pre>flow_profile poiseuille|womersley [-<pre>flow_harmonics N]
static PetscErrorCode ReadFlowInlet(MPI_Comm comm, DM dm, const std::string &name, const std::string &pre, const LabelRef &lab, bool axisymmetric, PetscReal nu, FlowInletBC &fb)
{
  std::string file, text;
  PetscBool   hasFile, hasValue, periodic = PETSC_FALSE, set;
  PetscFunctionBeginUser;
  fb.name         = name;
  fb.axisymmetric = axisymmetric;
  PetscCall(GetStringOption(pre + "flow_file", &file, &hasFile));
  PetscCall(GetStringOption(pre + "flow_value", &text, &hasValue));
  hasFile  = (PetscBool)(hasFile && !file.empty()); // an empty value clears an options file's setting
  hasValue = (PetscBool)(hasValue && !text.empty());
  PetscCheck(hasFile != hasValue, comm, PETSC_ERR_USER_INPUT, "a flow boundary needs exactly one of %sflow_file FILE and %sflow_value Q(t)", pre.c_str(), pre.c_str());
  PetscCall(PetscOptionsGetBool(NULL, NULL, (pre + "flow_periodic").c_str(), &periodic, &set));
  PetscCheck(!(periodic && hasValue), comm, PETSC_ERR_USER_INPUT, "%sflow_periodic applies to %sflow_file (write the expression periodic)", pre.c_str(), pre.c_str());
  if (hasFile) PetscCall(ReadFlowWaveform(comm, file, pre + "flow_file", periodic, &fb.Q));
  else {
    PetscCall(ParseExpression(comm, pre + "flow_value", text, &fb.Q.expr));
    PetscCheck(!fb.Q.expr.dependsOnSpace(), comm, PETSC_ERR_USER_INPUT, "%sflow_value is a flow rate Q(t): it must depend on t only", pre.c_str());
  }
  PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "flow_scale").c_str(), &fb.Q.scale, &set));
  PetscCheck(std::isfinite(fb.Q.scale), comm, PETSC_ERR_USER_INPUT, "%sflow_scale must be finite", pre.c_str());
  std::string profile = "poiseuille";
  PetscInt    harmonics = 10;
  PetscCall(GetStringOption(pre + "flow_profile", &profile, &set));
  if (profile.empty()) profile = "poiseuille"; // an empty value clears an options file's setting
  PetscCheck(profile == "poiseuille" || profile == "womersley", comm, PETSC_ERR_USER_INPUT, "unknown %sflow_profile '%s' (poiseuille|womersley)", pre.c_str(), profile.c_str());
  PetscCall(PetscOptionsGetInt(NULL, NULL, (pre + "flow_harmonics").c_str(), &harmonics, &set));
  PetscCheck(!set || profile == "womersley", comm, PETSC_ERR_USER_INPUT, "%sflow_harmonics applies to %sflow_profile womersley", pre.c_str(), pre.c_str());
  PetscCall(SetupFlowInletGeometry(dm, lab, fb));
  PetscCall(PetscPrintf(comm, "ifsi: flow-rate inlet '%s': area %g, Poiseuille radius %g, centre (%g, %g, %g), inflow along (%g, %g, %g)\n", name.c_str(), (double)fb.area, (double)fb.radius, (double)fb.centre[0],
                        (double)fb.centre[1], (double)fb.centre[2], -(double)fb.normal[0], -(double)fb.normal[1], -(double)fb.normal[2]));
  if (profile == "womersley") {
    fb.kinematicViscosity = nu;
    PetscCall(SetupWomersleyProfile(dm, lab, harmonics, fb));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode SetupBoundaryConditions(DM dm, BoundaryConditions &bcs, bool axisymmetric, PetscReal kinematicViscosity)
{
  MPI_Comm    comm = PetscObjectComm((PetscObject)dm);
  PetscInt    dim;
  std::string list;
  PetscBool   set;
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(dm, &dim));
  PetscCall(GetStringOption("-bc_list", &list, &set));
  const std::vector<std::string> names = SplitList(list);
  for (size_t i = 0; i < names.size(); ++i) {
    // (the step system finds each boundary's face terms by its name: one entry per name)
    PetscCheck(std::find(names.begin(), names.begin() + i, names[i]) == names.begin() + i, comm, PETSC_ERR_USER_INPUT, "boundary '%s' is listed twice in -bc_list", names[i].c_str());
    PetscCheck(names[i] != kTissueBoundary && names[i] != kMembraneBoundary, comm, PETSC_ERR_USER_INPUT, "-bc_list: '%s' is the name of ifsi's own boundary term (rename the group)", names[i].c_str());
  }
  for (const std::string &name : names) {
    const std::string pre = "-bc_" + name + "_";
    std::string       type;
    LabelRef          lab;
    PetscCall(GetStringOption(pre + "type", &type, &set));
    PetscCheck(set, comm, PETSC_ERR_USER_INPUT, "boundary '%s' is in -bc_list but %stype is not given", name.c_str(), pre.c_str());
    PetscCheck(type == "pressure" || type == "velocity" || type == "flow" || type == "noslip" || type == "clamped" || type == "free" || type == "absorbing" || type == "rcr", comm, PETSC_ERR_USER_INPUT,
               "unknown boundary condition kind '%s' for %stype (pressure|velocity|flow|noslip|clamped|free|absorbing|rcr)", type.c_str(), pre.c_str());
    PetscCall(GetRequiredLabel(dm, name, pre + "type " + type, &lab));
    if (type == "flow") { // flow-rate inlet: every velocity component from the profile
      auto fb = std::make_unique<FlowInletBC>();
      PetscCall(ReadFlowInlet(comm, dm, name, pre, lab, axisymmetric, kinematicViscosity, *fb));
      PetscInt comps[3] = {0, 1, 2};
      PetscCall(DMAddBoundary(dm, DM_BC_ESSENTIAL, name.c_str(), lab.label, 1, &lab.value, 0, dim, comps, (void (*)(void))FlowInletValue, NULL, fb.get(), NULL));
      bcs.flow.push_back(std::move(fb));
      continue;
    }
    if (type == "pressure" || type == "free" || type == "absorbing" || type == "rcr") {
      // open boundary: pressure P(t) (0 for free, absorbing and rcr) and backflow stabilisation
      std::string text = "0";
      PressureBC  pb;
      if (type == "rcr") {
        PetscCall(ReadWindkessel(comm, pre, pb.wk));
        pb.rcr = bcs.numRcr++;
        bcs.pcHist.push_back(pb.wk.Pc0);
      }
      if (type == "absorbing") {
        pb.absorbing = true;
        PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "impedance").c_str(), &pb.impedance, &set));
        PetscCheck(!set || (pb.impedance >= 0 && std::isfinite(pb.impedance)), comm, PETSC_ERR_USER_INPUT, "%simpedance must be >= 0", pre.c_str());
        PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "wave_speed").c_str(), &pb.wave_speed, &set));
        PetscCheck(!set || (pb.wave_speed > 0 && std::isfinite(pb.wave_speed)), comm, PETSC_ERR_USER_INPUT, "%swave_speed must be positive", pre.c_str());
      }
      if (type == "pressure") {
        PetscCall(GetStringOption(pre + "value", &text, &set));
        PetscCheck(set, comm, PETSC_ERR_USER_INPUT, "%svalue (the pressure P(t)) is required for a pressure boundary", pre.c_str());
      }
      PetscCall(ParseExpression(comm, pre + "value", text, &pb.P));
      PetscCheck(!pb.P.dependsOnSpace(), comm, PETSC_ERR_SUP, "%svalue must depend on t only (space-dependent tractions are not supported yet)", pre.c_str());
      PetscCheck((int)bcs.pressure.size() < kernels::kMaxPressureSlots, comm, PETSC_ERR_SUP, "at most %d pressure boundaries", kernels::kMaxPressureSlots);
      pb.name  = name;
      pb.label = lab;
      pb.slot  = (int)bcs.pressure.size();
      // backflow stabilisation of this open boundary (docs/theory.md §2.1)
      std::string kind = "velocity";
      PetscCall(GetStringOption(pre + "backflow", &kind, &set));
      const char *kinds[kernels::BF_NUM] = {"none", "velocity", "tangential", "gradient"};
      pb.backflow = -1;
      for (int k = 0; k < kernels::BF_NUM; ++k)
        if (kind == kinds[k]) pb.backflow = k;
      PetscCheck(pb.backflow >= 0, comm, PETSC_ERR_USER_INPUT, "unknown backflow stabilisation '%s' for %sbackflow (none|velocity|tangential|gradient)", kind.c_str(), pre.c_str());
      pb.backflow_beta = -1.0;
      PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "backflow_beta").c_str(), &pb.backflow_beta, &set));
      PetscCheck(!set || pb.backflow_beta >= 0, comm, PETSC_ERR_USER_INPUT, "%sbackflow_beta must be >= 0", pre.c_str());
      pb.backflow_normal_beta = 0.0;
      PetscCall(PetscOptionsGetReal(NULL, NULL, (pre + "backflow_normal_beta").c_str(), &pb.backflow_normal_beta, &set));
      PetscCheck(!set || pb.backflow_normal_beta >= 0, comm, PETSC_ERR_USER_INPUT, "%sbackflow_normal_beta must be >= 0", pre.c_str());
      // used by the tangential kind only; the others ignore it, so a run can switch the kind of an
      // options file that sets it
      PetscInt bd;
      PetscCall(DMAddBoundary(dm, DM_BC_NATURAL, name.c_str(), lab.label, 1, &lab.value, 0, 0, NULL, NULL, NULL, NULL, &bd));
      bcs.pressure.push_back(std::move(pb));
      // optional: velocity components held at zero on the open boundary (e.g. parallel inflow)
      PetscInt  fix[3], nfix = 3;
      PetscBool fset;
      PetscCall(PetscOptionsGetIntArray(NULL, NULL, (pre + "fix_components").c_str(), fix, &nfix, &fset));
      if (fset && nfix > 0) {
        for (PetscInt c = 0; c < nfix; ++c) PetscCheck(fix[c] >= 0 && fix[c] < dim, comm, PETSC_ERR_USER_INPUT, "%sfix_components: component %d out of range", pre.c_str(), (int)fix[c]);
        auto zb  = std::make_unique<VelocityBC>();
        zb->name = name + "_fixed";
        zb->u.assign(dim, Expression::constant(0.0));
        PetscCall(DMAddBoundary(dm, DM_BC_ESSENTIAL, zb->name.c_str(), lab.label, 1, &lab.value, 0, nfix, fix, (void (*)(void))VelocityValue, NULL, zb.get(), NULL));
        bcs.velocity.push_back(std::move(zb));
      }
      continue;
    }
    // essential: velocity profile, no-slip (fluid) or clamped (wall) — all on the velocity field
    auto vb  = std::make_unique<VelocityBC>();
    vb->name = name;
    vb->u.assign(dim, Expression::constant(0.0));
    if (type == "velocity") {
      const char *comp[3] = {"ux", "uy", "uz"};
      for (PetscInt c = 0; c < dim; ++c) {
        std::string text;
        PetscCall(GetStringOption(pre + comp[c], &text, &set));
        if (set) PetscCall(ParseExpression(comm, pre + comp[c], text, &vb->u[c]));
      }
    }
    PetscInt  comps[3] = {0, 1, 2}, nc = 3;
    PetscBool cset;
    PetscCall(PetscOptionsGetIntArray(NULL, NULL, (pre + "components").c_str(), comps, &nc, &cset));
    if (!cset) nc = dim;
    for (PetscInt c = 0; c < nc; ++c) PetscCheck(comps[c] >= 0 && comps[c] < dim, comm, PETSC_ERR_USER_INPUT, "%scomponents: component %d out of range", pre.c_str(), (int)comps[c]);
    PetscCall(DMAddBoundary(dm, DM_BC_ESSENTIAL, name.c_str(), lab.label, 1, &lab.value, 0, nc, comps, (void (*)(void))VelocityValue, NULL, vb.get(), NULL));
    bcs.velocity.push_back(std::move(vb));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode AttachPressureKernels(DM dm, const BoundaryConditions &bcs)
{
  PetscDS  ds;
  PetscInt nb;
  PetscFunctionBeginUser;
  PetscCall(DMGetDS(dm, &ds));
  PetscCall(PetscDSGetNumBoundary(ds, &nb));
  for (const PressureBC &pb : bcs.pressure) {
    for (PetscInt b = 0; b < nb; ++b) {
      PetscWeakForm wf;
      const char   *bname;
      PetscCall(PetscDSGetBoundary(ds, b, &wf, NULL, &bname, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL));
      if (pb.name != bname) continue;
      const OpenBoundaryKernels &k        = kOpenBoundaryKernels[pb.slot];
      const bool                 gradient = pb.backflow == kernels::BF_GRADIENT; // the only kind with gradient terms
      PetscCall(PetscWeakFormSetIndexBdResidual(wf, pb.label.label, pb.label.value, 0, 0, 0, k.f0, 0, gradient ? k.f1 : NULL));
      PetscCall(PetscWeakFormSetIndexBdJacobian(wf, pb.label.label, pb.label.value, 0, 0, 0, 0, k.g0, 0, NULL, 0, NULL, 0, gradient ? k.g3 : NULL));
    }
    // boundary integrals look up the auxiliary fields under the boundary's own key
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
