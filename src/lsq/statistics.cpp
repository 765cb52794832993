#include "ifsi/lsq/statistics.hpp"

#include "ifsi/lsq/dense.hpp"

#include <boost/math/special_functions/gamma.hpp>

#include <algorithm>
#include <cmath>
#include <exception>

namespace ifsi::lsq {

namespace {

std::vector<double> Sub(const std::vector<double> &H, int m, const std::vector<int> &r, const std::vector<int> &c)
{
  std::vector<double> s(r.size() * c.size());
  for (size_t i = 0; i < r.size(); ++i)
    for (size_t j = 0; j < c.size(); ++j) s[i * c.size() + j] = H[r[i] * m + c[j]];
  return s;
}

} // namespace

double Chi2Tail(double x, double k)
{
  if (!(x > 0) || !(k > 0)) return 1.0; // (no degrees of freedom: no evidence)
  if (std::isinf(x)) return 0.0;
  try {
    return boost::math::gamma_q(0.5 * k, 0.5 * x); // Q(k/2, x/2) = P(χ²_k > x)
  } catch (const std::exception &) { // Boost's default policy throws; nothing may cross the PETSc callers
    return NAN;
  }
}

std::vector<double> LaplaceStd(const std::vector<double> &H, int m, double J, long nObs, bool haveSigma)
{
  std::vector<double> stdv(m, INFINITY), Hinv;
  if (m <= 0 || !Invert(H, m, Hinv) || !(haveSigma || nObs > m)) return stdv;
  const double sigma2 = haveSigma ? 1.0 : 2.0 * J / (nObs - m);
  for (int i = 0; i < m; ++i) stdv[i] = Hinv[i * m + i] > 0 ? std::sqrt(sigma2 * Hinv[i * m + i]) : INFINITY;
  return stdv;
}

Projected ProjectOut(const std::vector<double> &H, const std::vector<double> &g, int m, const std::vector<int> &A, const std::vector<int> &C)
{
  Projected           pr;
  const int           a = (int)A.size(), k = (int)C.size();
  std::vector<double> HAAinv, HCA = Sub(H, m, C, A), HCC = Sub(H, m, C, C);
  if (a > 0 && !Invert(Sub(H, m, A, A), a, HAAinv)) return pr;
  // X = H_CA H_AA⁻¹ (k×a)
  std::vector<double> X(k * a, 0.0);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < a; ++j)
      for (int l = 0; l < a; ++l) X[i * a + j] += HCA[i * a + l] * HAAinv[l * a + j];
  pr.info = pr.rawInfo = HCC;
  pr.score.assign(k, 0.0);
  pr.raw.resize(k);
  for (int i = 0; i < k; ++i) {
    pr.raw[i]   = HCC[i * k + i];
    pr.score[i] = -g[C[i]];
    for (int j = 0; j < a; ++j) pr.score[i] += X[i * a + j] * g[A[j]];
    for (int l = 0; l < k; ++l)
      for (int j = 0; j < a; ++j) pr.info[i * k + l] -= X[i * a + j] * HCA[l * a + j];
  }
  pr.ok = true;
  return pr;
}

ScoreResult ScoreTest(const Projected &pr, bool nullAtBound)
{
  ScoreResult         s;
  const int           k = (int)pr.score.size();
  std::vector<double> Iinv;
  s.dof = k;
  s.gamma.assign(k, 0.0);
  if (!pr.ok || k == 0 || !Invert(pr.info, k, Iinv)) return s; // not identifiable: no evidence
  s.identifiable = 1.0;
  for (int i = 0; i < k; ++i) s.identifiable = std::min(s.identifiable, pr.raw[i] > 0 ? pr.info[i * k + i] / pr.raw[i] : 0.0);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) s.gamma[i] += Iinv[i * k + j] * pr.score[j];
  for (int i = 0; i < k; ++i) s.T += pr.score[i] * s.gamma[i];
  s.T = std::max(0.0, s.T);
  if (nullAtBound && k == 1 && pr.score[0] < 0) { // the data want γ below its bound: no evidence for the effect
    s.wrongSign = true;
    s.T = 0, s.p = 1, s.drop = 0, s.gamma[0] = 0;
    return s;
  }
  s.p    = Chi2Tail(s.T, k) * (nullAtBound && k == 1 ? 0.5 : 1.0);
  s.drop = 0.5 * s.T;
  return s;
}

std::vector<RunScore> ScanRuns(const Projected &pr, const std::vector<std::vector<std::vector<int>>> &lanes)
{
  std::vector<RunScore> out;
  const int             k = (int)pr.score.size();
  if (!pr.ok) return out;
  std::vector<double> u(k);
  for (size_t l = 0; l < lanes.size(); ++l)
    for (size_t a = 0; a < lanes[l].size(); ++a) {
      std::fill(u.begin(), u.end(), 0.0);
      for (size_t b = a; b < lanes[l].size(); ++b) {
        for (int i : lanes[l][b]) u[i] = 1.0;
        double su = 0, Iu = 0, Hu = 0;
        for (int i = 0; i < k; ++i) {
          su += u[i] * pr.score[i];
          for (int j = 0; j < k; ++j) Iu += u[i] * pr.info[i * k + j] * u[j], Hu += u[i] * pr.rawInfo[i * k + j] * u[j];
        }
        RunScore r;
        r.lane = (int)l, r.first = (int)a, r.last = (int)b;
        r.score.dof = 1;
        r.score.gamma = {0.0};
        if (Iu > 0 && Hu > 0) {
          r.score.identifiable = Iu / Hu;
          r.score.gamma[0]     = su / Iu;
          r.score.T            = su * su / Iu;
          r.score.p            = Chi2Tail(r.score.T, 1);
          r.score.drop         = 0.5 * r.score.T;
        }
        out.push_back(r);
      }
    }
  return out;
}

double ProjectedCosine(const std::vector<double> &H, int m, const std::vector<int> &A, int a, int b)
{
  const Projected pr = ProjectOut(H, std::vector<double>(m, 0.0), m, A, {a, b});
  if (!pr.ok || pr.info[0] <= 0 || pr.info[3] <= 0) return 0.0;
  return pr.info[1] / std::sqrt(pr.info[0] * pr.info[3]);
}

} // namespace ifsi::lsq
