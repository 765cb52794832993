#pragma once
// Boundary conditions from options, per physical-group name:
//   -bc_list inlet,outlet,wall_ends           boundaries that get a condition (others: stress-free)
//   -bc_<name>_type pressure|velocity|flow|noslip|clamped|free|absorbing|rcr
//                   (pressure, free, absorbing and rcr are open boundaries: they may carry a backflow
//                   stabilisation; absorbing: the traction −Z Q n with the characteristic impedance
//                   Z = ρ_f c/A of the section, the linearised absorbing condition of Nobile–Vergara,
//                   docs/theory.md §2.6; -bc_<name>_impedance Z or -bc_<name>_wave_speed c override
//                   the Moens–Korteweg c from -E, the wall thickness and ν)
//   rcr: a three-element Windkessel P = R_p Q + P_c, C dP_c/dt = Q − (P_c − P_d)/R_d, traction −P n,
//                   implicit in the step (include/ifsi/windkessel.hpp, docs/theory.md §2.7):
//                   -bc_<name>_rcr_Rp, _rcr_C, _rcr_Rd (required; R_p, C >= 0, R_d > 0), -bc_<name>_rcr_Pd
//                   distal pressure (default 0), -bc_<name>_rcr_Pc0 P_c at t = 0 (default P_d); Q is the
//                   physical flux (2π ∫ u·n r dr under -axisymmetric, per unit depth in plane 2D)
//   flow: a flow-rate inlet, the Dirichlet Poiseuille profile carrying Q(t) into the domain
//                   (include/ifsi/flow_inlet.hpp): -bc_<name>_flow_file FILE (two columns t Q) or
//                   -bc_<name>_flow_value "expr(t)", -bc_<name>_flow_periodic, -bc_<name>_flow_scale s,
//                   -bc_<name>_flow_profile poiseuille|womersley (default poiseuille; womersley: a
//                   periodic file, ν from -mu/-rho_f), -bc_<name>_flow_harmonics N (default 10)
//   -bc_<name>_backflow none|velocity|tangential|gradient   open boundaries: backflow stabilisation
//                   (default velocity); -bc_<name>_backflow_beta β its coefficient (default -backflow_beta);
//                   -bc_<name>_backflow_normal_beta β_n: tangential also penalises the normal part (default 0)
//   -bc_<name>_value "expr(t)"                pressure P(t): T_f n = −P n on the moved boundary
//   -bc_<name>_ux/_uy/_uz "expr(x,y,z,t)"     Dirichlet velocity components (type velocity)
//   -bc_<name>_components 0,1                 constrained components (velocity/noslip/clamped; default all)
//   -bc_<name>_fix_components 1               pressure/free: also hold these velocity components at 0
// Expressions use muparser syntax (include/ifsi/expression.hpp).
#include "ifsi/expression.hpp"
#include "ifsi/flow_inlet.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/windkessel.hpp"

#include <memory>
#include <string>
#include <vector>

namespace ifsi {

// The names of the natural boundaries ifsi adds itself (DMAddBoundary), beside the -bc_list ones:
// the step system finds each boundary's face terms by its name, so -bc_list may not use them
inline constexpr const char *kTissueBoundary = "tissue", *kMembraneBoundary = "membrane";

struct VelocityBC {
  std::string             name;
  std::vector<Expression> u; // one per component
};

struct PressureBC { // an open (natural) boundary: pressure P(t), 0 for `free`
  std::string name;
  LabelRef    label;
  Expression  P;
  int         slot;          // index into the kernel constants (C_PRES0 + slot, C_BF_*0 + slot)
  int         backflow;      // kernels::Backflow
  PetscReal   backflow_beta; // < 0: the global -backflow_beta
  PetscReal   backflow_normal_beta; // tangential: coefficient of the normal part (default 0)
  bool        absorbing = false;     // type absorbing: traction −Z Q n (StepSystem)
  PetscReal   impedance = -1;        // Z (< 0: from the wave speed)
  PetscReal   wave_speed = -1;       // c (< 0: Moens–Korteweg)
  int         rcr = -1;              // type rcr: its index among the Windkessel outlets (FsiState's P_c)
  Windkessel  wk;                    // type rcr: its parameters
};

struct BoundaryConditions {
  std::vector<std::unique_ptr<VelocityBC>> velocity; // owned contexts of the essential BCs
  std::vector<PressureBC>                  pressure;
  std::vector<std::unique_ptr<FlowInletBC>> flow;    // owned contexts of the flow-rate inlets
  int                                      numRcr = 0; // Windkessel outlets among `pressure`
  // the explicit Windkessel state of the step being assembled: P_c,hist per RCR outlet (set by
  // FsiState::LoadAux, read by the step system's constants)
  std::vector<PetscReal>                   pcHist;
};

// Register essential and natural conditions on the FSI DM (field 0 = velocity). Call before
// DMCreateDS; the natural-condition kernels are attached afterwards by AttachPressureKernels.
// axisymmetric: fluxes of flow-rate inlets and Windkessel outlets are 2π ∫ · r dr.
PetscErrorCode SetupBoundaryConditions(DM dm, BoundaryConditions &bcs, bool axisymmetric = false, PetscReal kinematicViscosity = 0);
PetscErrorCode AttachPressureKernels(DM dm, const BoundaryConditions &bcs);

} // namespace ifsi
