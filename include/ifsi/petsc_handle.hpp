#pragma once
// Thin move-only owners of PETSc handles (in the spirit of dolfinx): deleted copy,
// .get() for raw access, destructor never throws (it only reports).
#include <petsc.h>
#include <utility>

namespace ifsi {

template <typename T, PetscErrorCode (*Destroy)(T *)>
class Handle {
public:
  Handle() = default;
  explicit Handle(T h) : h_(h) {}
  Handle(const Handle &)            = delete;
  Handle &operator=(const Handle &) = delete;
  Handle(Handle &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  Handle &operator=(Handle &&o) noexcept
  {
    if (this != &o) {
      reset();
      h_ = std::exchange(o.h_, nullptr);
    }
    return *this;
  }
  ~Handle() { reset(); }

  void reset() noexcept
  {
    if (h_) {
      PetscErrorCode ierr = Destroy(&h_);
      if (ierr) (void)PetscError(PETSC_COMM_SELF, __LINE__, "Handle::reset", __FILE__, ierr, PETSC_ERROR_REPEAT, "destroy failed");
      h_ = nullptr;
    }
  }
  T    get() const { return h_; }
  T   *out() { reset(); return &h_; } // for Create(..., h.out()): destroys what it held
  T    release() { return std::exchange(h_, nullptr); } // give up ownership (caller destroys)
  operator T() const { return h_; }
  explicit operator bool() const { return h_ != nullptr; }

private:
  T h_ = nullptr;
};

using DMHandle   = Handle<DM, DMDestroy>;
using VecHandle  = Handle<Vec, VecDestroy>;
using MatHandle  = Handle<Mat, MatDestroy>;
using KSPHandle  = Handle<KSP, KSPDestroy>;
using ISHandle   = Handle<IS, ISDestroy>;
using FEHandle   = Handle<PetscFE, PetscFEDestroy>;
using ViewerHandle = Handle<PetscViewer, PetscViewerDestroy>;
using RandomHandle = Handle<PetscRandom, PetscRandomDestroy>;
using VecScatterHandle = Handle<VecScatter, VecScatterDestroy>;
using TaoHandle = Handle<Tao, TaoDestroy>;

} // namespace ifsi
