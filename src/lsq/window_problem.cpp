#include "ifsi/lsq/window_problem.hpp"

#include "ifsi/lsq/taylor.hpp"
#include "ifsi/options.hpp"

#include <petscmat.h>

#include <cctype>
#include <cstdint>
#include <cstdlib>
#include <dirent.h>
#include <string>
#include <unistd.h>
#include <utility>

namespace ifsi::lsq {

namespace {
static_assert(sizeof(PetscReal) == sizeof(double) && sizeof(PetscScalar) == sizeof(double), "checkpoints keep PetscReal as double");

// the files <prefix>-<j>.h5 (rank 0 lists them, every rank learns them), with their j; a
// <prefix>-<j>.h5.tmp, what a write killed part-way leaves (no write is in flight here), is removed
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
        if (n.size() > base.size() + 7 && n.compare(0, base.size(), base) == 0 && n.compare(n.size() - 7, 7, ".h5.tmp") == 0) {
          unlink((dir + "/" + n).c_str());
          continue;
        }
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

// FNV-1a over bytes (the data's, the options' identity), appended to a key as two exact doubles
struct Fnv {
  std::uint64_t h = 1469598103934665603ull;
  void          Add(const void *data, size_t n)
  {
    const unsigned char *p = static_cast<const unsigned char *>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
    h = (h ^ n) * 1099511628211ull;
  }
  void Into(std::vector<double> &key) const
  {
    key.push_back((double)(h >> 32));
    key.push_back((double)(h & 0xffffffffull));
  }
};

// the options database without the options that only steer the run, not its numbers (where it
// writes, whether it resumes, how often it reports or checkpoints, how long the fit may go on)
PetscErrorCode OptionsIdentity(std::string &out)
{
  char *all;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetAll(NULL, &all));
  const std::string text(all);
  PetscCall(PetscFree(all));
  static const char *steer[] = {"restart", "output_dir", "checkpoint_every", "window_checkpoint_interval", "window_progress", "window_max_it", "steady_max_steps", "max_steps", "options_left", "options_view", "allow_unused_options", "memory_view", "info"};
  out.clear();
  bool skip = false;
  for (size_t a = text.find_first_not_of(' '); a != std::string::npos;) {
    const size_t      b   = text.find(' ', a);
    const std::string tok = text.substr(a, b == std::string::npos ? std::string::npos : b - a);
    a                     = b == std::string::npos ? b : text.find_first_not_of(' ', b);
    if (tok.size() > 1 && tok[0] == '-' && std::isalpha((unsigned char)tok[1])) { // an option's name (a value may be a negative number)
      const std::string name = tok.substr(1);
      skip                   = name.rfind("log_", 0) == 0 || name.rfind("malloc", 0) == 0 || name.rfind("on_error", 0) == 0;
      for (const char *s : steer) skip = skip || name == s;
    }
    if (!skip) out += tok + " ";
  }
  PetscFunctionReturn(0);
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
  ckptPrefix_ = prefix, ckptInterval_ = interval, announce_ = resume;
  PetscCall(RunKey(comm, runKey_));
  saved_.clear();
  PetscCall(ListEvaluationFiles(comm, prefix, files));
  for (const auto &f : files) {
    nextSeq_ = PetscMax(nextSeq_, f.first + 1);
    if (!resume) { // an earlier run's, not resumed: removed once this run writes or accepts (not by a run that stops at once)
      saved_.push_back({f.second, {}, 0, false, 0});
      continue;
    }
    SavedEvaluation     s{f.second, {}, 0, false, 0};
    std::vector<double> scalars;
    CheckpointHeader    h;
    PetscErrorCode      ierr;
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL)); // another run's file (ranks, layout): passed over
    ierr = ReadCheckpoint(comm, f.second, &h, {}, {{"key", &s.key}, {"scalars", &scalars}});
    PetscCall(PetscPopErrorHandler());
    int bad = ierr != 0 || scalars.size() < 5;
    PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &bad, 1, MPI_INT, MPI_MAX, comm)); // (every rank passes it over, or none)
    if (bad) {
      PetscCall(PetscPrintf(comm, "ifsi estimate: %s is not a checkpoint of this run (ranks or layout): not resumed from\n", f.second.c_str()));
      continue;
    }
    s.step = h.step, s.steady = scalars[2] != 0, s.steadyK = (PetscInt)scalars[4];
    saved_.push_back(s);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::PruneSaved(const std::function<bool(const SavedEvaluation &)> &keep)
{
  PetscMPIInt                  rank;
  std::vector<SavedEvaluation> kept;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(PetscObjectComm((PetscObject)fs_.st.w.get()), &rank));
  for (const SavedEvaluation &s : saved_) {
    if (keep(s)) kept.push_back(s);
    else {
      if (!rank) unlink(s.path.c_str());
      if (s.path == curPath_) curPath_.clear();
    }
  }
  saved_ = std::move(kept);
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::KeepEvaluationOf(const std::vector<PetscReal> &theta)
{
  std::vector<double> key;
  PetscFunctionBeginUser;
  if (ckptPrefix_.empty()) PetscFunctionReturn(0);
  PetscCall(EvaluationKey(theta, key));
  PetscCall(PruneSaved([&](const SavedEvaluation &s) { return s.key == key; }));
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::RunKey(MPI_Comm comm, std::vector<double> &key)
{
  PetscReal nrm;
  PetscFunctionBeginUser;
  key.assign(1, fc_.ph.dt);
  PetscCall(MatNorm(Bw_, NORM_FROBENIUS, &nrm)); // the observation operator (re-linearised surfaces move it)
  key.push_back(nrm);
  {
    Fnv f;
    for (const std::vector<double> *a : {&meas_.disp, &meas_.weight, &meas_.times}) f.Add(a->data(), a->size() * sizeof(double));
    f.Into(key);
  }
  { // the options (physics, solvers) and the partition: each rank's ownership, local sizes and coordinates
    std::string opts;
    Fnv         f;
    PetscCall(OptionsIdentity(opts));
    f.Add(opts.data(), opts.size());
    f.Into(key);
    PetscMPIInt size;
    PetscInt    lw, le, nw, ne;
    Vec         coords;
    PetscScalar csum = 0;
    PetscCallMPI(MPI_Comm_size(comm, &size));
    PetscCall(VecGetOwnershipRange(fs_.st.w, &lw, NULL));
    PetscCall(VecGetOwnershipRange(fs_.st.eta, &le, NULL));
    PetscCall(VecGetLocalSize(fs_.st.wLoc, &nw));
    PetscCall(VecGetLocalSize(fs_.st.etaLoc, &ne));
    PetscCall(DMGetCoordinatesLocal(fc_.disc.dm, &coords));
    if (coords) PetscCall(VecSum(coords, &csum));
    const double mine[5] = {(double)lw, (double)le, (double)nw, (double)ne, PetscRealPart(csum)};
    std::vector<double> all(5 * size);
    PetscCallMPI(MPI_Allgather(mine, 5, MPI_DOUBLE, all.data(), 5, MPI_DOUBLE, comm));
    key.insert(key.end(), all.begin(), all.end());
  }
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
  // runKey_'s first part (Δt, |B_w|, the data's hash), the start's norms, then the rest (the
  // order of the files written since 25 Dec 2026)
  const auto mid = runKey_.begin() + 4;
  key.insert(key.end(), runKey_.begin(), mid);
  for (Vec v : {start_.w.get(), start_.eta.get(), bEtaStart_.cur.get()}) {
    PetscCall(VecNorm(v, NORM_2, &nrm)); // (a later window's start state)
    key.push_back(nrm);
  }
  key.insert(key.end(), mid, runKey_.end());
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::CheckpointIfDue(bool atEnd, const std::vector<double> &key, PetscInt step, PetscInt n1, const WindowEval &ev, PetscInt steadyK)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  PetscMPIInt    rank;
  PetscLogDouble now;
  int            d = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank && ckptInterval_ >= 0) { // rank 0's clock decides for all (a write is collective)
    PetscCall(PetscTime(&now));
    d = (atEnd ? now - evalStart_ : now - lastWrite_) >= ckptInterval_;
  }
  PetscCallMPI(MPI_Bcast(&d, 1, MPI_INT, 0, comm));
  if (d) PetscCall(WriteEvaluation(key, step, n1, ev, steadyK));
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

PetscErrorCode WindowProblem::WriteEvaluation(const std::vector<double> &key, PetscInt step, PetscInt n1, const WindowEval &ev, PetscInt steadyK)
{
  MPI_Comm            comm   = PetscObjectComm((PetscObject)fs_.st.w.get());
  const bool          steady = steadyCached_;
  std::vector<double> k(key), scalars = {ev.J, (double)ev.nObs, steady ? 1.0 : 0.0, (double)n1, (double)steadyK}, steadyX(steadyX_.begin(), steadyX_.end()), steadyActive;
  WindowEval          e(ev);
  PetscFunctionBeginUser;
  for (bool b : steadyActive_) steadyActive.push_back(b ? 1 : 0);
  if (!dirMade_) { // (the output directory is otherwise made after the first step: a steady start may take hours)
    const size_t slash = ckptPrefix_.rfind('/');
    if (slash != std::string::npos) PetscCall(MakeOutputDirectory(comm, ckptPrefix_.substr(0, slash)));
    dirMade_ = true;
  }
  // Before the first step's unknown-option check (afterFirstStep_ pending: a run with a typo may
  // be hours into its steady start) nothing of an earlier run is touched: its files stay, and the
  // fit's start is saved only where no partial summary exists
  const bool checked = !afterFirstStep_;
  if (beforeCheckpoint_) PetscCall(beforeCheckpoint_(checked));
  if (checked) PetscCall(PruneSaved([](const SavedEvaluation &s) { return !s.key.empty(); })); // an earlier run's files (not resumed) go once this run writes its own
  if (curPath_.empty()) curPath_ = ckptPrefix_ + "-" + std::to_string(nextSeq_++) + ".h5";
  NamedArrays a = EvaluationArrays(e, scalars, steadyX, steadyActive, steady);
  a.insert(a.begin(), {"key", &k});
  PetscLogDouble t0, t1;
  PetscCall(PetscTime(&t0));
  PetscCall(WriteCheckpoint(comm, curPath_, {step, step * fc_.ph.dt}, {}, a)); // (a failed write stops the run: a rank's HDF5 error mid-way would leave the others in a collective call)
  PetscCall(PetscTime(&t1));
  if (ckptInterval_ > 0 && progressEvery_ >= 0) { // (a long evaluation's: every S seconds)
    if (steadyK > 0) PetscCall(PetscPrintf(comm, "  evaluation: checkpoint after pseudo-step %d of its steady start in %s (%.1f s)\n", (int)steadyK, curPath_.c_str(), (double)(t1 - t0)));
    else PetscCall(PetscPrintf(comm, "  evaluation: checkpoint at step %d of %d in %s (%.1f s)\n", (int)(step - n0_), (int)(n1 - n0_), curPath_.c_str(), (double)(t1 - t0)));
  }
  bool found = false;
  for (SavedEvaluation &s : saved_)
    if (s.path == curPath_) s.key = key, s.step = step, s.steady = steady, s.steadyK = steadyK, found = true;
  if (!found) saved_.push_back({curPath_, key, step, steady, steadyK});
  PetscCall(PetscTime(&lastWrite_));
  PetscFunctionReturn(0);
}

PetscErrorCode WindowProblem::ResumeEvaluation(const std::vector<double> &key, PetscInt n1, WindowEval &ev, PetscInt *nFrom, bool *resumed, PetscInt *steadyFrom, bool *tried)
{
  MPI_Comm               comm = PetscObjectComm((PetscObject)fs_.st.w.get());
  const SavedEvaluation *best = nullptr;
  PetscFunctionBeginUser;
  *resumed = false, *steadyFrom = 0, *tried = false;
  auto later = [](const SavedEvaluation &a, const SavedEvaluation &b) { return a.step != b.step ? a.step > b.step : (a.steadyK == 0) != (b.steadyK == 0) ? a.steadyK == 0 : a.steadyK > b.steadyK; }; // (a finished steady start after one in progress)
  for (const SavedEvaluation &s : saved_)
    if (s.key == key && s.step >= n0_ && s.step <= n1 && (!best || later(s, *best))) best = &s;
  if (!best && announce_) { // (-restart's first evaluation: why the files an earlier run left are not used)
    PetscInt others = 0;
    for (const SavedEvaluation &s : saved_) others += !s.key.empty();
    if (others) PetscCall(PetscPrintf(comm, "ifsi estimate: none of the %d evaluation checkpoints in the output directory is of this evaluation (another θ, window, data or options): it runs from its window's start\n", (int)others));
  }
  announce_ = false;
  if (!best) PetscFunctionReturn(0);
  const PetscInt m = NumParameters();
  if (best->steady) {
    steadySens_.resize(m);
    PetscCall(SetUpStart(steady_));
    for (WindowStart &w : steadySens_) PetscCall(SetUpStart(w));
  }
  std::vector<double> scalars, steadyX, steadyActive;
  CheckpointHeader    h;
  const std::vector<PetscReal> theta(ev.theta);
  PetscErrorCode               ierr;
  *tried = true;
  PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL)); // a file of another layout (its scan read only the key): passed over
  ierr = ReadCheckpoint(comm, best->path, &h, {}, EvaluationArrays(ev, scalars, steadyX, steadyActive, best->steady));
  PetscCall(PetscPopErrorHandler());
  int bad = ierr != 0;
  PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &bad, 1, MPI_INT, MPI_MAX, comm)); // (every rank starts afresh, or none)
  if (bad) { // (the state, the sensitivities and the steady start's cache may be part-read: Evaluate starts afresh, the cache cold)
    PetscCall(PetscPrintf(comm, "ifsi estimate: %s does not match this run's layout: the evaluation starts from its window's start\n", best->path.c_str()));
    steadyCached_ = false;
    saved_.erase(saved_.begin() + (best - saved_.data()));
    PetscFunctionReturn(0);
  }
  ev.J = scalars[0], ev.nObs = (PetscInt)scalars[1], ev.theta = theta;
  if (best->steady) {
    steadyX_.assign(steadyX.begin(), steadyX.end());
    steadyActive_.assign(steadyActive.size(), false);
    for (size_t i = 0; i < steadyActive.size(); ++i) steadyActive_[i] = steadyActive[i] != 0;
  }
  steadyCached_ = best->steady;
  *nFrom = best->step, *resumed = true, *steadyFrom = best->steadyK, curPath_ = best->path;
  if (best->steadyK > 0) PetscCall(PetscPrintf(comm, "  evaluation: resumed from %s in its steady start, after pseudo-step %d\n", best->path.c_str(), (int)best->steadyK));
  else PetscCall(PetscPrintf(comm, "  evaluation: resumed from %s at step %d of %d%s\n", best->path.c_str(), (int)(best->step - n0_), (int)(n1 - n0_), best->step == n1 ? " (complete)" : ""));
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
