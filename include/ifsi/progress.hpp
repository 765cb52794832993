#pragma once
// Progress lines of long runs: the time left, from the mean time per unit of work so far.
#include <petsctime.h>

#include <cstdio>
#include <string>

namespace ifsi {

class Progress {
public:
  explicit Progress(long total = 0) : total_(total) { PetscTime(&t0_); }
  void Reset(long total)
  {
    total_ = total;
    PetscTime(&t0_);
  }
  // "ETA 1m05s" after `done` of the total units (what is left at the mean rate so far)
  std::string Eta(long done) const
  {
    PetscLogDouble now;
    PetscTime(&now);
    if (done <= 0 || total_ <= done) return done >= total_ ? "ETA 0s" : "ETA ?";
    const long left = (long)((now - t0_) / done * (total_ - done) + 0.5);
    char       buf[32];
    if (left >= 3600) std::snprintf(buf, sizeof(buf), "ETA %ldh%02ldm", left / 3600, (left % 3600) / 60);
    else if (left >= 60) std::snprintf(buf, sizeof(buf), "ETA %ldm%02lds", left / 60, left % 60);
    else std::snprintf(buf, sizeof(buf), "ETA %lds", left);
    return buf;
  }

private:
  long           total_;
  PetscLogDouble t0_ = 0;
};

} // namespace ifsi
