// The results of `ifsi estimate` on disk: estimate.json (records, χ², the error check) and
// estimate.h5 (the same records as arrays), written atomically through io/.
#include "estimate_internal.hpp"

#include "ifsi/io/files.hpp"
#include "ifsi/io/json.hpp"
#include "ifsi/parameterization.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace ifsi {

SequenceSpread SequenceChi2(const std::vector<EstimateRecord> &res, const std::vector<PetscReal> *disc)
{
  SequenceSpread sp;
  PetscReal      sw = 0, swe = 0;
  std::vector<std::pair<PetscReal, PetscReal>> es; // E, s
  for (size_t k = 0; k < res.size(); ++k) {
    const EstimateRecord &r  = res[k];
    const PetscReal       s0 = std::isfinite(r.stdTotal) ? r.stdTotal : r.std.empty() ? NAN : r.std[0];
    const PetscReal       s  = disc && k < disc->size() ? std::hypot(s0, (*disc)[k]) : s0;
    if (!(std::isfinite(s) && s > 0)) continue;
    es.push_back({r.theta[0], s});
    sw += 1 / (s * s), swe += r.theta[0] / (s * s);
  }
  sp.n = (PetscInt)es.size();
  if (sp.n < 2) return sp;
  sp.weightedMean = swe / sw, sp.weightedMeanStd = 1 / std::sqrt(sw);
  PetscReal c = 0;
  for (const auto &[e, s] : es) c += (e - sp.weightedMean) * (e - sp.weightedMean) / (s * s);
  sp.chi2 = c / (sp.n - 1);
  return sp;
}

PetscErrorCode WarnSequenceSpread(MPI_Comm comm, const std::string &name, const SequenceSpread &sp, const char *note)
{
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: the per-instant %s spread is %.3g times its stds (chi^2 per instant %.3g over %d instants%s): model or discretisation error the stds do not hold; one %s per window: -estimate_mode window\n", name.c_str(),
                        (double)std::sqrt(sp.chi2), (double)sp.chi2, (int)sp.n, note, name.c_str()));
  PetscFunctionReturn(0);
}

// estimate.json: one record per instant (per-instant mode) or per window (window mode), the
// misfit against the noise level, and (with -error_check) the discretisation error bar
io::Json SummaryJson(const EstimateOutcome &o)
{
  const EstimateOptions &eo     = o.eo;
  const bool             window = eo.mode == "window";
  const size_t           m      = o.names.size();
  const auto            &res    = o.results;
  std::vector<PetscReal> mean(m, 0.0), var(m, 0.0);
  for (const auto &r : res)
    for (size_t i = 0; i < m; ++i) mean[i] += r.theta[i] / res.size();
  for (const auto &r : res)
    for (size_t i = 0; i < m; ++i) var[i] += (r.theta[i] - mean[i]) * (r.theta[i] - mean[i]) / std::max<size_t>(1, res.size() - 1);
  for (auto &v : var) v = std::sqrt(v);
  const std::string over = window ? "windows" : "instants";
  io::Json    j;
  j["data"] = eo.data, j["mode"] = eo.mode, j["parameterization"] = o.kind, j["parameters"] = o.names;
  j["time_scheme"] = o.timeScheme, j["dt"] = o.dt, j["dm_refine"] = o.refine;
  j["E0"] = eo.E0, j["E_min"] = eo.Emin, j["E_max"] = eo.Emax, j["variable"] = eo.variable;
  j["cold_start"] = (bool)eo.coldStart;
  j["reg_tikhonov"] = eo.xi, j["reg_log"] = eo.xiLog, j["reg_log_p"] = eo.pLog, j["reg_log_w1inf"] = eo.xiW, j["reg_E_ref"] = eo.Ereg, j["reg_morozov"] = eo.morozovTau;
  if (window) j["window_instants"] = eo.windowInstants;
  if (o.pass > 0) j["relinearise_pass"] = o.pass, j["relinearised_about"] = io::NumberList(o.passTheta);
  if (o.inFit) { // (partial summaries: -restart resumes this fit from its last accepted iterate)
    const FitInProgress &f = *o.inFit;
    io::Json             q;
    q["window"] = f.window, q["stage"] = f.stage, q["stage_instants"] = f.stageSize, q["theta"] = io::NumberList(f.theta), q["lambda"] = f.lambda;
    q["stage_iterations"] = f.stageIts, q["iterations_before"] = f.itsBefore, q["state_solves"] = f.stateSolves, q["sensitivity_solves"] = f.sensitivitySolves;
    j["fit_in_progress"] = q;
  }
  j["E_mean"] = io::Number(mean[0]), j["E_std_over_" + over] = io::Number(var[0]);
  if (!window) { // the sequence's spread against its stds (χ² per instant ≈ 1 when the stds explain it)
    j["per_instant_state"] = eo.stateE > 0 ? "E=" + std::to_string(eo.stateE) : eo.instantState;
    j["per_instant_horizon"] = eo.horizon, j["per_instant_penalty"] = eo.penalty, j["estimate_linearised_step"] = (bool)eo.linearisedStep, j["per_instant_inherited_std"] = (bool)eo.inheritedStd;
    const SequenceSpread sp = o.haveSigma ? SequenceChi2(res) : SequenceSpread(); // (without σ from the data the stds are the residual's: at round-off for noise-free data)
    io::Json             q;
    q["chi2_per_instant"] = io::Number(sp.chi2), q["spread_over_std"] = io::Number(std::sqrt(sp.chi2)), q["n"] = sp.n;
    q["weighted_mean"] = io::Number(sp.weightedMean), q["weighted_mean_std"] = io::Number(sp.weightedMeanStd);
    q["warn_above"] = eo.sequenceChi2Warn, q["consistent"] = std::isfinite(sp.chi2) && eo.sequenceChi2Warn > 0 ? io::Json(sp.chi2 <= eo.sequenceChi2Warn) : io::Json(nullptr);
    j["sequence"] = q;
  }
  j["theta_mean"] = io::NumberList(mean), j["theta_std_over_" + over] = io::NumberList(var);
  io::Json hist = io::Json::array();
  for (const auto &h : o.history) hist.push_back(m == 1 ? io::Number(h[0]) : io::NumberList(h));
  j[std::string("first_") + (window ? "window" : "instant") + "_history"] = hist;
  // misfit against the noise level: χ² per datum = 2J/n_obs with W = 1/σ² from the data (≈ 1
  // when the model explains the data to the noise)
  PetscReal J = 0;
  PetscInt  nObs = 0;
  for (const auto &r : res) J += r.J, nObs += r.nObs;
  j["sigma_from_data"] = o.haveSigma;
  j["chi2_per_datum"]  = o.haveSigma && nObs > 0 ? io::Number(2 * J / nObs) : io::Json(nullptr);
  io::Json list = io::Json::array();
  for (const auto &r : res) {
    io::Json e;
    e["t"] = r.t;
    if (window) e["t_first"] = r.tFirst, e["n_instants"] = r.nInstants;
    e["converged"] = r.converged, e["stop"] = r.stop;
    e["E"] = io::Number(r.theta[0]), e["laplace_std"] = io::Number(r.std[0]), e["std_total"] = io::Number(r.stdTotal), e["inherited_gain"] = io::Number(r.gain), e["theta"] = io::NumberList(r.theta), e["theta_std"] = io::NumberList(r.std);
    e["J"] = r.J, e["n_obs"] = r.nObs, e["chi2_per_datum"] = o.haveSigma && r.nObs > 0 ? io::Number(2 * r.J / r.nObs) : io::Json(nullptr);
    if (!r.thetaEvaluated.empty()) e["linearised_from"] = io::NumberList(r.thetaEvaluated);
    e["gradient_norm"] = r.gnorm, e["iterations"] = r.its, e["state_solves"] = r.stateSolves, e["adjoint_solves"] = r.adjointSolves, e["sensitivity_solves"] = r.sensitivitySolves, e["reg_scale"] = r.regScale;
    list.push_back(e);
  }
  j[over] = list;
  if (!o.errorCheck.is_null()) j["error_check"] = o.errorCheck;
  return j;
}

// rank 0 writes, atomically (an earlier result survives a failed write); collective: every rank
// learns the outcome (a checkpoint is written mid-run: an error on rank 0 alone would leave the
// others waiting); not collective on a failure path, where the ranks may not all be here
PetscErrorCode WriteSummary(MPI_Comm comm, const std::string &path, const EstimateOutcome &o, bool collective)
{
  PetscMPIInt rank;
  int         failed = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) {
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
    failed = io::WriteTextFile(path, SummaryJson(o).dump(2) + "\n") != 0;
    PetscCall(PetscPopErrorHandler());
  }
  if (collective) PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, collective ? comm : PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "cannot write %s", path.c_str());
  PetscFunctionReturn(0);
}

namespace {
PetscReal Real(const io::Json &v) { return v.is_null() ? NAN : v.get<double>(); } // null: not available
std::vector<PetscReal> Reals(const io::Json &a)
{
  std::vector<PetscReal> v;
  for (const auto &x : a) v.push_back(Real(x));
  return v;
}
} // namespace

PetscErrorCode ReadPartialSummary(MPI_Comm comm, const std::string &path, EstimateOutcome &o)
{
  const EstimateOptions &eo     = o.eo;
  const bool             window = eo.mode == "window";
  std::string            text;
  PetscMPIInt            rank;
  long long              len = -1;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) {
    std::ifstream f(path, std::ios::binary);
    if (f) text.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()), len = (long long)text.size();
  }
  PetscCallMPI(MPI_Bcast(&len, 1, MPI_LONG_LONG, 0, comm));
  PetscCheck(len >= 0, comm, PETSC_ERR_FILE_OPEN, "-restart: cannot read %s (no interrupted estimation in this -output_dir)", path.c_str());
  text.resize((size_t)len);
  PetscCallMPI(MPI_Bcast(text.data(), (int)len, MPI_CHAR, 0, comm));
  const io::Json j = io::Json::parse(text, nullptr, false);
  PetscCheck(!j.is_discarded() && j.is_object(), comm, PETSC_ERR_FILE_UNEXPECTED, "-restart: %s is not an estimate summary", path.c_str());
  const std::string over = window ? "windows" : "instants";
  auto              same = [&](const char *key, const io::Json &v) { return j.contains(key) && j[key] == v; };
  std::string       differ; // the first setting that differs
  const std::vector<std::pair<const char *, io::Json>> settings = {
    {"mode", eo.mode}, {"data", eo.data}, {"parameters", o.names}, {"E0", eo.E0}, {"E_min", eo.Emin}, {"E_max", eo.Emax}, {"variable", eo.variable}, {"dt", o.dt}, {"dm_refine", o.refine}, {"time_scheme", o.timeScheme},
    {"reg_tikhonov", eo.xi}, {"reg_log", eo.xiLog}, {"reg_log_w1inf", eo.xiW}, {"reg_E_ref", eo.Ereg}, {"reg_morozov", eo.morozovTau}};
  for (const auto &kv : settings)
    if (differ.empty() && !same(kv.first, kv.second)) differ = kv.first;
  if (differ.empty() && j.value("cold_start", false) != (bool)eo.coldStart) differ = "cold_start"; // (absent before it existed: false)
  if (differ.empty() && j.value("reg_log_p", 0.0) != eo.pLog) differ = "reg_log_p";
  if (differ.empty() && !window && j.value("per_instant_horizon", (PetscInt)1) != eo.horizon) differ = "per_instant_horizon";
  if (differ.empty() && !window && j.value("per_instant_penalty", 0.0) != eo.penalty) differ = "per_instant_penalty";
  // (-estimate_linearised_step and -per_instant_inherited_std are not compared: the replay follows
  // each record as it was made, linearised_from or not, and the inherited std changes no estimate)
  if (differ.empty() && !window && j.value("per_instant_state", std::string("carried")) != (eo.stateE > 0 ? "E=" + std::to_string(eo.stateE) : eo.instantState)) differ = "per_instant_state";
  if (differ.empty() && window && !same("window_instants", eo.windowInstants)) differ = "window_instants";
  if (differ.empty() && !j.contains(over)) differ = over;
  PetscCheck(differ.empty(), comm, PETSC_ERR_USER_INPUT, "-restart: %s was written by another estimation (its %s differs from this run's)", path.c_str(), differ.c_str());
  o.results.clear(), o.history.clear();
  std::string bad; // a malformed record (nlohmann throws on a missing key or a wrong type)
  // each value finite and within its parameter's bounds (E's, or an effect's own)
  auto checkBounds = [&](const std::vector<PetscReal> &values, const std::string &what) {
    if (values.size() != o.names.size()) throw std::runtime_error(what + " has " + std::to_string(values.size()) + " parameters");
    for (size_t i = 0; i < values.size(); ++i)
      if (!std::isfinite(values[i]) || (i < o.lower.size() && (values[i] < o.lower[i] || values[i] > o.upper[i]))) throw std::runtime_error(what + " " + o.names[i] + " = " + std::to_string(values[i]) + " is not within its bounds");
  };
  try {
    for (const auto &e : j.at(over)) {
      EstimateRecord r{};
      r.t = Real(e.at("t")), r.tFirst = window ? Real(e.at("t_first")) : r.t;
      r.J = Real(e.at("J")), r.gnorm = Real(e.at("gradient_norm"));
      r.theta = Reals(e.at("theta")), r.std = Reals(e.at("theta_std"));
      r.its = e.at("iterations"), r.stateSolves = e.at("state_solves"), r.adjointSolves = e.at("adjoint_solves"), r.sensitivitySolves = e.at("sensitivity_solves");
      r.nInstants = window ? e.at("n_instants").get<PetscInt>() : 1;
      r.stdTotal = e.contains("std_total") ? Real(e.at("std_total")) : NAN, r.gain = e.contains("inherited_gain") ? Real(e.at("inherited_gain")) : NAN;
      if (e.contains("linearised_from")) r.thetaEvaluated = Reals(e.at("linearised_from"));
      r.regScale = Real(e.at("reg_scale")), r.nObs = e.at("n_obs"), r.converged = e.at("converged"), r.stop = e.at("stop");
      if (!r.thetaEvaluated.empty() && r.thetaEvaluated.size() != r.theta.size()) throw std::runtime_error("a record's linearised_from has " + std::to_string(r.thetaEvaluated.size()) + " values");
      if (r.theta.size() != o.names.size() || r.std.size() != o.names.size()) throw std::runtime_error("a record has " + std::to_string(r.theta.size()) + " parameters");
      for (const auto &[values, what] : {std::pair{&r.theta, "parameter"}, std::pair{&r.thetaEvaluated, "linearised_from"}})
        if (!values->empty()) checkBounds(*values, std::string("a record's ") + what);
      o.results.push_back(r);
    }
    o.pass = j.value("relinearise_pass", (PetscInt)0);
    o.passTheta = j.contains("relinearised_about") ? Reals(j.at("relinearised_about")) : std::vector<PetscReal>();
    if (o.pass < 0 || (o.pass > 0 && o.passTheta.size() != o.names.size())) throw std::runtime_error("relinearise_pass " + std::to_string(o.pass) + " without the fit it re-linearised about");
    if (o.pass > 0) checkBounds(o.passTheta, "relinearised_about");
    o.inFit.reset();
    if (window && j.contains("fit_in_progress")) {
      const io::Json &q = j.at("fit_in_progress");
      FitInProgress   f;
      f.window = q.at("window"), f.stage = q.at("stage"), f.stageSize = q.at("stage_instants"), f.theta = Reals(q.at("theta")), f.lambda = Real(q.at("lambda"));
      f.stageIts = q.at("stage_iterations"), f.itsBefore = q.at("iterations_before"), f.stateSolves = q.at("state_solves"), f.sensitivitySolves = q.at("sensitivity_solves");
      checkBounds(f.theta, "fit in progress's");
      if (!(f.lambda > 0 && std::isfinite(f.lambda)) || f.window < 0 || f.stage < 0 || f.stageSize < 1 || f.stageIts < 0) throw std::runtime_error("fit_in_progress is malformed");
      o.inFit = f;
    }
    const std::string hkey = std::string("first_") + (window ? "window" : "instant") + "_history";
    if (j.contains(hkey))
      for (const auto &h : j.at(hkey)) o.history.push_back(h.is_array() ? Reals(h) : std::vector<PetscReal>{Real(h)});
  } catch (const std::exception &ex) {
    bad = ex.what();
  }
  PetscCheck(bad.empty(), comm, PETSC_ERR_FILE_UNEXPECTED, "-restart: %s: %s", path.c_str(), bad.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode CheckReplayed(MPI_Comm comm, const EstimateRecord &r, PetscReal t)
{
  PetscFunctionBeginUser;
  PetscCheck(std::abs(r.t - t) <= 1e-12 * PetscMax(1.0, std::abs(t)), comm, PETSC_ERR_USER_INPUT, "-restart: an interrupted estimate is at t = %.10g, this run's instant at %.10g (other data, sampling or -dt)", (double)r.t, (double)t);
  PetscFunctionReturn(0);
}

// estimate.h5: the same records as estimate.json as arrays (n_est estimates × m parameters),
// plus the parameter centroids of a cell-wise field. Rank 0, atomically.
PetscErrorCode WriteEstimateTable(const std::string &path, const Parameterization &par, PetscInt dim, const std::vector<EstimateRecord> &res, size_t nParameters)
{
  const unsigned long long ne = res.size(), m = nParameters;
  io::Hdf5Writer           h5;
  PetscFunctionBeginUser;
  PetscCall(h5.Open(path));
  auto column = [&](const char *name, auto get) {
    std::vector<double> v;
    for (const auto &r : res) v.push_back(get(r));
    h5.Dataset(name, {ne}, v.data());
  };
  column("t", [](const EstimateRecord &r) { return r.t; });
  column("t_first", [](const EstimateRecord &r) { return r.tFirst; });
  column("J", [](const EstimateRecord &r) { return r.J; });
  column("gradient_norm", [](const EstimateRecord &r) { return r.gnorm; });
  column("iterations", [](const EstimateRecord &r) { return (double)r.its; });
  column("state_solves", [](const EstimateRecord &r) { return (double)r.stateSolves; });
  column("adjoint_solves", [](const EstimateRecord &r) { return (double)r.adjointSolves; });
  column("sensitivity_solves", [](const EstimateRecord &r) { return (double)r.sensitivitySolves; });
  column("reg_scale", [](const EstimateRecord &r) { return r.regScale; });
  column("converged", [](const EstimateRecord &r) { return r.converged ? 1.0 : 0.0; });
  std::vector<double> th, sd;
  for (const auto &r : res)
    for (unsigned long long i = 0; i < m; ++i) th.push_back(r.theta[i]), sd.push_back(std::isfinite(r.std[i]) ? r.std[i] : -1.0);
  h5.Dataset("theta", {ne, m}, th.data());
  h5.Dataset("theta_std", {ne, m}, sd.data()); // −1: not available
  if (!par.centroids.empty()) h5.Dataset("parameter_centroids", {(unsigned long long)par.size(), (unsigned long long)dim}, par.centroids.data());
  PetscCall(h5.Close());
  PetscFunctionReturn(0);
}

} // namespace ifsi
