#pragma once
// Volume terms of a PetscFE problem (the FSI step, the ALE extension), assembled by our own
// element loop (docs/theory.md §3, "Assembly approach"):
// PETSc's tabulation of each field's PetscFE at its own quadrature (so the dof order and the
// integration rule are PETSc's), the closure indices, local offsets and affine cell geometry
// cached once, every solution and auxiliary field evaluated once per point, the region's module
// kernels (physics_modules.hpp) called once per point, the contraction using that a vector
// Lagrange basis function has one nonzero component, and the Jacobian and residual in one pass.
// The PetscFE path (DMPlexSNESComputeJacobianFEM/ResidualFEM with the χ-dispatching kernels) is
// the reference it is tested against (-check_assembly).
// The natural boundaries' face integrals the same way (SetupFaces/AssembleFaces): the kernels of
// the DS's weak forms, PETSc's face quadrature and face tabulation, the face geometry (PETSc's
// DMFieldCreateFEGeom) and the support cell's closure cached once. PETSc's own face path
// (DMPlexComputeBdJacobianSingle) rebuilds all of that on every call: it was 40-70 % of a 3D
// step's assembly with a tissue support on the outer wall (docs/benchmarks.md).
#include <petscdmplex.h>
#include <petscds.h>

#include <map>
#include <string>
#include <vector>

namespace ifsi {

// The pointwise volume kernels of one region, in PETSc's kernel signatures.
struct VolumeModule {
  std::string    name;
  // residual per test field f (0: w, 1: p): f0[f], f1[f] (NULL = no term)
  PetscPointFunc f0[2] = {nullptr, nullptr}, f1[2] = {nullptr, nullptr};
  // Jacobian per (test, trial) pair and kind g0..g3 (NULL = no term)
  PetscPointJac  g[2][2][4] = {};
  // every term of the module is proportional to this kernel constant (−1: none), so that the
  // assembler skips the region when it is zero (the pieces M_i, r_i of a wall parameter)
  PetscInt       scaleConstant = -1;
  // the auxiliary fields whose gradients the kernels read (bit f for field f): the assembler
  // evaluates only these (PETSc's path evaluates all; the reference test compares the two)
  unsigned       auxGradients = ~0u;
  // the module's kernels are the axisymmetric forms (they need kernels::C_AXI = 1)
  bool           axisymmetric = false;
};


// -assembly fast|petscfe: the cell assembler (default) or PETSc's PetscFE path (the reference)
PetscErrorCode ReadAssemblyKind(MPI_Comm comm, bool *reference);

// ‖A − B‖_F / ‖B‖_F for two matrices of one pattern (A is overwritten with A − B): how far the
// cell assembler's matrix A is from the reference B
PetscErrorCode RelativeDifference(Mat A, Mat B, PetscReal *rel);

class CellAssembler {
public:
  // dm's fields (at most two) with the auxiliary fields of dmAux (its local vector is given to
  // Assemble); cell c (local, from the first cell) gets modules[moduleOf[c]].
  PetscErrorCode Setup(DM dm, DM dmAux, std::vector<VolumeModule> modules, std::vector<PetscInt> moduleOf);
  // J += volume Jacobian and fLoc += volume residual at the local state xLoc (with its boundary
  // values), the local aux vector auxLoc and the kernel constants c; either J or fLoc may be NULL.
  // J is not assembled (MatAssembly is the caller's, after the boundary terms). cells (optional,
  // one flag per local cell): only the flagged cells, for a term known to vanish elsewhere (a
  // stiffness piece is zero where its map is).
  PetscErrorCode Assemble(Vec xLoc, Vec auxLoc, PetscInt nc, const PetscScalar c[], Mat J, Vec fLoc, const std::vector<char> *cells = nullptr);
  // The face terms of every natural (non-essential) boundary of dm's DS, after Setup. gates: per
  // boundary name, kernel constants one of which every term of that boundary is proportional to
  // (AssembleFaces skips the boundary when all are zero: a parameter piece or a flux functional
  // that does not involve it); a boundary without an entry is always integrated.
  PetscErrorCode SetupFaces(DM dm, DM dmAux, const std::map<std::string, std::vector<PetscInt>> &gates);
  // J += the face Jacobians and fLoc += the face residuals (either may be NULL), as Assemble
  PetscErrorCode AssembleFaces(Vec xLoc, Vec auxLoc, PetscInt nc, const PetscScalar c[], Mat J, Vec fLoc);

private:
  // A field's basis: component comp[b] and scalar node node[b] of each basis function b (a
  // blocked Lagrange basis is node-major, component-minor), the scalar tabulation in sets_[set]
  struct Basis {
    PetscInt              off = 0, Nb = 0, Nc = 0, set = 0;
    std::vector<PetscInt> comp, node;
  };
  // a scalar tabulation shared by the fields that have it (w and the vector aux fields: P2)
  struct ScalarSet {
    PetscInt               n = 0;
    std::vector<PetscReal> B, D; // [q][n] values, [q][n][dim] reference derivatives
    PetscInt               dpOff = 0; // its physical derivatives in Dp_
  };
  // the fields of a DS tabulated at point set r of T (the cell's quadrature: r = 0; a face's: its
  // local face number), their scalar tabulations added to sets
  PetscErrorCode TabulateFields(PetscDS ds, PetscTabulation *T, PetscInt r, std::vector<ScalarSet> &sets, std::vector<Basis> &out);
  // Dp_ = the physical derivatives of every scalar basis of sets at point q (cell map invJ)
  void PhysicalDerivatives(const std::vector<ScalarSet> &sets, PetscInt q, const PetscReal invJ[]);
  // Fe_, Ke_ += the contributions of point q (weight wq) of the cell whose jets are loaded
  void AddResidualAt(PetscInt q, PetscReal wq, const PetscReal xq[], const VolumeModule &mod, PetscInt nc, const PetscScalar c[]);
  void AddJacobianAt(PetscInt q, PetscReal wq, const PetscReal xq[], const VolumeModule &mod, PetscInt nc, const PetscScalar c[]);
  // Fe_ += f0_, f1_ tested by field fi's basis at point q of sets; Ke_ += g0..g3 (NULL: no term)
  // of the pair (fi, fj)
  void ContractResidual(const std::vector<ScalarSet> &sets, const std::vector<Basis> &bases, PetscInt q, PetscReal wq, PetscInt fi);
  void ContractJacobian(const std::vector<ScalarSet> &sets, const std::vector<Basis> &bases, PetscInt q, PetscReal wq, PetscInt fi, PetscInt fj, const PetscScalar *g0, const PetscScalar *g1, const PetscScalar *g2, const PetscScalar *g3);
  // values (and, where wanted, gradients) of the fields at point q of sets
  void Jets(const std::vector<ScalarSet> &sets, PetscInt q, const std::vector<Basis> &bases, const std::vector<PetscScalar> &coef, const std::vector<PetscInt> &off, unsigned gradMask, std::vector<PetscScalar> &val, std::vector<PetscScalar> &grad) const;

  // the faces of one natural boundary: its kernels (test field `field`), gates, and per face
  // the support cell (local index), its local face number, the normal, and per point the
  // physical point and weight
  struct FaceSet {
    std::string            name;
    PetscInt               field = 0;
    PetscBdPointFunc       f0 = nullptr, f1 = nullptr;
    PetscBdPointJac        g[2][4] = {};
    std::vector<PetscInt>  gates, cell, face;
    std::vector<PetscReal> n, x, w, invJ;
  };

  PetscInt               dim_ = 0, Nq_ = 0, totDim_ = 0, totDimAux_ = 0;
  std::vector<PetscReal> qpts_, qw_;
  std::vector<ScalarSet> sets_;
  std::vector<Basis>     fields_, aux_;
  std::vector<PetscInt>  uOff_, uOffx_, aOff_, aOffx_;
  std::vector<VolumeModule> modules_;
  // per local cell
  std::vector<PetscInt>  module_, lidx_, gidx_, aidx_;
  std::vector<PetscReal> geom_; // v0[dim], J[dim²], invJ[dim²], detJ
  PetscInt               geomSize_ = 0;
  // faces: the fields tabulated at the face quadrature of each local face number r
  PetscInt                            Nqf_ = 0;
  std::vector<std::vector<ScalarSet>> faceSets_;
  std::vector<std::vector<Basis>>     faceFields_, faceAux_;
  std::vector<FaceSet>                faces_;
  // work
  std::vector<PetscScalar> coef_, coefA_, u_, ux_, a_, ax_, Ke_, Fe_, f0_, f1_, g_[4], H_;
  std::vector<PetscReal>   Dp_; // [set][node][dim] physical derivatives at the current point
};

} // namespace ifsi
