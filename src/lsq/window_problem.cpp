#include "ifsi/lsq/window_problem.hpp"

#include "ifsi/lsq/taylor.hpp"

#include <petscmat.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <utility>

namespace ifsi::lsq {

namespace {
static_assert(sizeof(PetscReal) == sizeof(double) && sizeof(PetscScalar) == sizeof(double), "checkpoints keep PetscReal as double");

// the files <prefix>-<j>.h5 (rank 0 lists them, every rank learns them), with their j
PetscErrorCode ListEvaluationFiles(MPI_Comm comm, const std::string &prefix, std::vector<std::pair<PetscInt, std::string>> &files)
{
  PetscMPIInt rank;
  std::string names; // "j path\n" per file
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) {
    const size_t      slash = prefix.rfind('/');
    const std::string dir = slash == std::string::npos ? "." : prefix.substr(0, slash), base = prefix.substr(slash == std::string::npos ? 0 : slash + 1) + "-";
    if (DIR *d = opendir(dir.c_str())) {
      while (const dirent *e = readdir(d)) {
        const std::string n = e->d_name;
        if (n.size() <= base.size() + 3 || n.compare(0, base.size(), base) != 0 || n.compare(n.size() - 3, 3, ".h5") != 0) continue;
        const std::string j = n.substr(base.size(), n.size() - base.size() - 3);
        if (j.find_first_not_of("0123456789") != std::string::npos) continue;
        names += j + " " + dir + "/" + n + "\n";
      }
      closedir(d);
    }
  }
  int len = (int)names.size();
  PetscCallMPI(MPI_Bcast(&len, 1, MPI_INT, 0, comm));
  names.resize(len);
  PetscCallMPI(MPI_Bcast(names.data(), len, MPI_CHAR, 0, comm));
  files.clear();
  for (size_t a = 0, b; a < names.size(); a = b + 1) {
    b                 = names.find('\n', a);
    const size_t sp   = names.find(' ', a);
    files.push_back({(PetscInt)std::atol(names.substr(a, sp - a).c_str()), names.substr(sp + 1, b - sp - 1)});
  }
  PetscFunctionReturn(0);
}

// FNV-1a over the bytes of the arrays (the data's identity), as two exact doubles
void HashInto(const std::vector<const std::vector<double> *> &arrays, std::vector<double> &key)
{
  std::uint64_t h = 1469598103934665603ull;
  for (const std::vector<double> *a : arrays) {
    const unsigned char *p = reinterpret_cast<const unsigned char *>(a->data());
    for (size_t i = 0; i < a->size() * sizeof(double); ++i) h = (h ^ p[i]) * 1099511628211ull;
    h = (h ^ a->size()) * 1099511628211ull;
  }
  key.push_back((double)(h >> 32));
  key.push_back((double)(h & 0xffffffffull));
}
} // namespace

std::string EvaluationCheckpointPrefix(const std::string &dir) { return dir + "/evaluation"; }

PetscErrorCode RemoveEvaluationCheckpoints(MPI_Comm comm, const std::string &prefix)
{
  std::vector<std::pair<PetscInt, std::string>> files;
  PetscMPIInt                                   rank;
  PetscFunctionBeginUser;
  PetscCall(ListEvaluationFiles(comm, prefix, files));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank)
    for (const auto &f : files) unlink(f.second.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::SetEvaluationCheckpoints(const std::string &prefix, PetscReal interval, bool resume)
{
  MPI_Comm                                      comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  std::vector<std::pair<PetscInt, std::string>> files;
  PetscFunctionBeginUser;
  ckptPrefix_ = prefix, ckptInterval_ = interval;
  saved_.clear();
  PetscCall(ListEvaluationFiles(comm, prefix, files));
  for (const auto &f : files) {
    nextSeq_ = PetscMax(nextSeq_, f.first + 1);
    if (!resume) continue;
    SavedEvaluation     s{f.second, {}, 0, false};
    std::vector<double> scalars;
    CheckpointHeader    h;
    PetscErrorCode      ierr;
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL)); // another run's file (ranks, layout): passed over
    ierr = ReadCheckpoint(comm, f.second, &h, {}, {{"key", &s.key}, {"scalars", &scalars}});
    PetscCall(PetscPopErrorHandler());
    if (ierr || scalars.size() < 4) {
      PetscCall(PetscPrintf(comm, "ifsi estimate: %s is not a checkpoint of this run (ranks or layout): not resumed from\n", f.second.c_str()));
      continue;
    }
    s.step = h.step, s.steady = scalars[2] != 0;
    saved_.push_back(s);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::KeepEvaluationOf(const std::vector<PetscReal> &theta)
{
  MPI_Comm            comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  PetscMPIInt         rank;
  std::vector<double> key;
  PetscFunctionBeginUser;
  if (ckptPrefix_.empty()) PetscFunctionReturn(0);
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(EvaluationKey(theta, key));
  std::vector<SavedEvaluation> kept;
  for (SavedEvaluation &s : saved_) {
    if (s.key == key) kept.push_back(s);
    else {
      if (!rank) unlink(s.path.c_str());
      if (s.path == curPath_) curPath_.clear();
    }
  }
  saved_ = std::move(kept);
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::EvaluationKey(const std::vector<PetscReal> &x, std::vector<double> &key)
{
  const PetscInt m = NumParameters();
  PetscReal      nrm;
  PetscFunctionBeginUser;
  key.assign(x.begin(), x.end());
  key.push_back((double)x.size());
  key.push_back((double)n0_);
  key.push_back((double)m);
  for (PetscInt i = 0; i < m; ++i) key.push_back(Active(i) ? 1 : 0);
  key.push_back(keepAll_ ? 1 : 0);
  key.push_back(fc_.ph.dt);
  PetscCall(MatNorm(Bw_, NORM_FROBENIUS, &nrm)); // the observation operator (re-linearised surfaces move it)
  key.push_back(nrm);
  HashInto({&meas_.disp, &meas_.weight, &meas_.times}, key);
  for (Vec v : {start_.w.get(), start_.eta.get(), bEtaStart_.cur.get()}) {
    PetscCall(VecNorm(v, NORM_2, &nrm)); // (a later window's start state)
    key.push_back(nrm);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::CheckpointDue(bool atEnd, bool *due)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  PetscMPIInt    rank;
  PetscLogDouble now;
  int            d = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank && ckptInterval_ >= 0) { // rank 0's clock decides for all (a write is collective)
    PetscCall(PetscTime(&now));
    const size_t slash = ckptPrefix_.rfind('/');
    struct stat  st;
    d = (atEnd ? now - evalStart_ : now - lastWrite_) >= ckptInterval_ && (slash == std::string::npos || stat(ckptPrefix_.substr(0, slash).c_str(), &st) == 0); // (the output directory is made after the first step)
  }
  PetscCallMPI(MPI_Bcast(&d, 1, MPI_INT, 0, comm));
  *due = d != 0;
  PetscFunctionReturn(0);
}

NamedArrays WindowProblem::EvaluationArrays(WindowEval &ev, std::vector<double> &scalars, std::vector<double> &steadyX, std::vector<double> &steadyActive, bool withSteady)
{
  NamedArrays a = {{"scalars", &scalars}, {"g", &ev.g}, {"H", &ev.H}, {"fit", &ev.fit}, {"sfit", &ev.sFit}, {"fit_times", &ev.fitTimes}, {"g_inst", &ev.gInst}, {"h_inst", &ev.hInst}, {"s_all", &ev.sAll}};
  auto state = [&](const std::string &tag, const FsiState &s, const ObservedDisplacement &b) {
    const std::vector<Vec> v = s.All();
    for (size_t j = 0; j < v.size(); ++j) a.push_back({tag + "_" + std::to_string(j), nullptr, v[j]});
    a.push_back({tag + "_beta", nullptr, b.cur});
    a.push_back({tag + "_beta_prev", nullptr, b.prev});
  };
  state("state", fs_.st, bEta_);
  for (size_t i = 0; i < sens_.size(); ++i) state("sens" + std::to_string(i), sens_[i], bsEta_[i]);
  if (withSteady) {
    a.push_back({"steady_x", &steadyX});
    a.push_back({"steady_active", &steadyActive});
    state("steady", steady_.st, steady_.bEta);
    for (size_t i = 0; i < steadySens_.size(); ++i) state("steady_sens" + std::to_string(i), steadySens_[i].st, steadySens_[i].bEta);
  }
  return a;
}

PetscErrorCode WindowProblem::WriteEvaluation(const std::vector<double> &key, PetscInt step, PetscInt n1, const WindowEval &ev)
{
  MPI_Comm            comm   = PetscObjectComm((PetscObject)fs_.st.w.get());
  const bool          steady = steadyCached_;
  std::vector<double> k(key), scalars = {ev.J, (double)ev.nObs, steady ? 1.0 : 0.0, (double)n1}, steadyX(steadyX_.begin(), steadyX_.end()), steadyActive;
  WindowEval          e(ev);
  PetscFunctionBeginUser;
  for (bool b : steadyActive_) steadyActive.push_back(b ? 1 : 0);
  if (curPath_.empty()) curPath_ = ckptPrefix_ + "-" + std::to_string(nextSeq_++) + ".h5";
  NamedArrays a = EvaluationArrays(e, scalars, steadyX, steadyActive, steady);
  a.insert(a.begin(), {"key", &k});
  PetscLogDouble t0, t1;
  PetscCall(PetscTime(&t0));
  PetscCall(WriteCheckpoint(comm, curPath_, {step, step * fc_.ph.dt}, {}, a));
  PetscCall(PetscTime(&t1));
  if (ckptInterval_ > 0 && progressEvery_ >= 0) PetscCall(PetscPrintf(comm, "  evaluation: checkpoint at step %d of %d in %s (%.1f s)\n", (int)(step - n0_), (int)(n1 - n0_), curPath_.c_str(), (double)(t1 - t0))); // (a long evaluation's: every S seconds)
  bool found = false;
  for (SavedEvaluation &s : saved_)
    if (s.path == curPath_) s.key = key, s.step = step, s.steady = steady, found = true;
  if (!found) saved_.push_back({curPath_, key, step, steady});
  PetscCall(PetscTime(&lastWrite_));
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::ResumeEvaluation(const std::vector<double> &key, PetscInt n1, WindowEval &ev, PetscInt *nFrom, bool *resumed)
{
  MPI_Comm               comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  const SavedEvaluation *best = nullptr;
  PetscFunctionBeginUser;
  *resumed = false;
  for (const SavedEvaluation &s : saved_)
    if (s.key == key && s.step >= n0_ && s.step <= n1 && (!best || s.step > best->step)) best = &s;
  if (!best) PetscFunctionReturn(0);
  const PetscInt m = NumParameters();
  if (best->steady) { // (set up as CopyStart does)
    steadySens_.resize(m);
    std::vector<WindowStart *> starts = {&steady_};
    for (WindowStart &w : steadySens_) starts.push_back(&w);
    for (WindowStart *w : starts)
      if (!w->st.w) {
        PetscCall(w->st.Setup(fc_.disc, fc_.ph));
        PetscCall(w->bEta.Setup(base_, fc_.ph));
      }
  }
  std::vector<double> scalars, steadyX, steadyActive;
  CheckpointHeader    h;
  const std::vector<PetscReal> theta(ev.theta);
  PetscCall(ReadCheckpoint(comm, best->path, &h, {}, EvaluationArrays(ev, scalars, steadyX, steadyActive, best->steady)));
  ev.J = scalars[0], ev.nObs = (PetscInt)scalars[1], ev.theta = theta;
  if (best->steady) {
    steadyX_.assign(steadyX.begin(), steadyX.end());
    steadyActive_.assign(steadyActive.size(), false);
    for (size_t i = 0; i < steadyActive.size(); ++i) steadyActive_[i] = steadyActive[i] != 0;
  }
  steadyCached_ = best->steady;
  *nFrom = best->step, *resumed = true, curPath_ = best->path;
  PetscCall(PetscPrintf(comm, "  evaluation: resumed from %s at step %d of %d%s\n", best->path.c_str(), (int)(best->step - n0_), (int)(n1 - n0_), best->step == n1 ? " (complete)" : ""));
  PetscFunctionReturn(0);
}

PetscErrorCode WindowTaylorTest(MPI_Comm comm, WindowProblem &prob, const std::vector<PetscReal> &theta, PetscInt n1, PetscReal J0, const std::vector<PetscReal> &dir, PetscReal gd)
{
  PetscFunctionBeginUser;
  PetscCall(TaylorTest(comm, J0, gd, [&](PetscReal h, PetscReal *Jh) {
    std::vector<PetscReal> th(theta);
    WindowEval             evh;
    PetscFunctionBeginUser;
    for (size_t i = 0; i < th.size(); ++i) th[i] += h * dir[i];
    PetscCall(prob.Evaluate(th, n1, evh));
    *Jh = evh.J;
    PetscFunctionReturn(0);
  }));
  PetscFunctionReturn(0);
}

} // namespace ifsi::lsq
