// The score-test statistics of ifsi diagnose (src/diagnose/statistics.cpp) against independent
// computations on linear least-squares problems r(θ) = S θ − d (W = I):
// - the Schur complement and the effective score against an explicit Gram–Schmidt projection;
// - T/2 against the exact misfit drop when C is added and everything refitted (exact for a
//   linear model);
// - χ² tails against tabulated quantiles; under "no effect" T averages k over 4000 noise draws;
// - the one-sided rule and the projected cosine of two parallel / orthogonal columns;
// - the run scan of a located candidate: the run of the hidden signal wins, and its T/2 is the
//   exact misfit drop of a refit with the run's summed column added (linear model).
#include "ifsi/lsq/dense.hpp"
#include "ifsi/lsq/statistics.hpp"

#include <cmath>
#include <cstdio>
#include <random>

using namespace ifsi::lsq;

static int failures = 0;
static void check(bool ok, const char *what, double v)
{
  std::printf("%s %s (%.6g)\n", ok ? "PASS" : "FAIL", what, v);
  failures += !ok;
}

// columns cols of S (n×m column-major as vectors)
static double LeastSquaresMisfit(const std::vector<std::vector<double>> &S, const std::vector<int> &cols, const std::vector<double> &d)
{
  const int           k = (int)cols.size(), n = (int)d.size();
  std::vector<double> H(k * k, 0.0), b(k, 0.0), Hinv;
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j)
      for (int r = 0; r < n; ++r) H[i * k + j] += S[cols[i]][r] * S[cols[j]][r];
    for (int r = 0; r < n; ++r) b[i] += S[cols[i]][r] * d[r];
  }
  Invert(H, k, Hinv);
  std::vector<double> th(k, 0.0);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) th[i] += Hinv[i * k + j] * b[j];
  double J = 0;
  for (int r = 0; r < n; ++r) {
    double res = -d[r];
    for (int i = 0; i < k; ++i) res += S[cols[i]][r] * th[i];
    J += 0.5 * res * res;
  }
  return J;
}

int main()
{
  std::mt19937                     gen(7);
  std::normal_distribution<double> N(0.0, 1.0);
  const int                        n = 200, m = 5;
  std::vector<std::vector<double>> S(m, std::vector<double>(n));
  for (auto &c : S)
    for (double &v : c) v = N(gen);
  for (int r = 0; r < n; ++r) S[3][r] += 0.8 * S[0][r]; // candidate 3 partly explained by A = {0, 1}
  const std::vector<int> A = {0, 1}, C = {3, 4};
  std::vector<double>    d(n);
  for (int r = 0; r < n; ++r) d[r] = 1.3 * S[0][r] - 0.4 * S[1][r] + 0.3 * S[3][r] + 0.2 * S[4][r] + 0.5 * N(gen);
  // the fit of A alone, then g, H of all columns at it (γ_C = 0)
  std::vector<double> HAA(4), bA(2), HAAinv, thA(2, 0.0);
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j)
      for (int r = 0; r < n; ++r) HAA[i * 2 + j] += S[A[i]][r] * S[A[j]][r];
    for (int r = 0; r < n; ++r) bA[i] += S[A[i]][r] * d[r];
  }
  Invert(HAA, 2, HAAinv);
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) thA[i] += HAAinv[i * 2 + j] * bA[j];
  std::vector<double> res(n), H(m * m, 0.0), g(m, 0.0);
  for (int r = 0; r < n; ++r) res[r] = S[0][r] * thA[0] + S[1][r] * thA[1] - d[r];
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < m; ++j)
      for (int r = 0; r < n; ++r) H[i * m + j] += S[i][r] * S[j][r];
    for (int r = 0; r < n; ++r) g[i] += S[i][r] * res[r];
  }
  // explicit projection: Gram–Schmidt basis of A, P⊥ S_c
  std::vector<std::vector<double>> Q;
  for (int a : A) {
    std::vector<double> q = S[a];
    for (const auto &p : Q) {
      double dot = 0;
      for (int r = 0; r < n; ++r) dot += p[r] * q[r];
      for (int r = 0; r < n; ++r) q[r] -= dot * p[r];
    }
    double nn = 0;
    for (double v : q) nn += v * v;
    for (double &v : q) v /= std::sqrt(nn);
    Q.push_back(q);
  }
  std::vector<std::vector<double>> P;
  for (int c : C) {
    std::vector<double> q = S[c];
    for (const auto &p : Q) {
      double dot = 0;
      for (int r = 0; r < n; ++r) dot += p[r] * S[c][r];
      for (int r = 0; r < n; ++r) q[r] -= dot * p[r];
    }
    P.push_back(q);
  }
  const Projected pr = ProjectOut(H, g, m, A, C);
  double          errI = 0, errU = 0;
  for (int i = 0; i < 2; ++i) {
    double u = 0;
    for (int r = 0; r < n; ++r) u -= P[i][r] * res[r];
    errU = std::max(errU, std::abs(pr.score[i] - u) / std::abs(u));
    for (int j = 0; j < 2; ++j) {
      double I = 0;
      for (int r = 0; r < n; ++r) I += P[i][r] * P[j][r];
      errI = std::max(errI, std::abs(pr.info[i * 2 + j] - I) / std::abs(pr.info[i * 2 + i]));
    }
  }
  check(errI < 1e-12, "Schur complement = Gram matrix of the projected sensitivities", errI);
  check(errU < 1e-10, "effective score = projected sensitivities against the residual", errU);
  const ScoreResult s     = ScoreTest(pr, false);
  const double      exact = LeastSquaresMisfit(S, A, d) - LeastSquaresMisfit(S, {0, 1, 3, 4}, d);
  check(std::abs(s.drop - exact) < 1e-10 * exact, "predicted misfit drop T/2 = exact drop of the joint refit (linear model)", std::abs(s.drop - exact) / exact);
  check(std::abs(Chi2Tail(3.841459, 1) - 0.05) < 1e-6 && std::abs(Chi2Tail(5.991465, 2) - 0.05) < 1e-6 && std::abs(Chi2Tail(11.070498, 5) - 0.05) < 1e-6 && std::abs(Chi2Tail(124.342, 100) - 0.05) < 1e-5,
        "chi2 tails at the tabulated 95 % quantiles (k = 1, 2, 5, 100)", Chi2Tail(3.841459, 1));
  // calibration under the null: d = S_A θ + noise, T ~ χ²_2
  double    meanT = 0, reject = 0;
  const int draws = 4000;
  for (int it = 0; it < draws; ++it) {
    std::vector<double> r0(n), g0(m, 0.0);
    for (int r = 0; r < n; ++r) r0[r] = N(gen);
    // residual of the A-fit of pure noise: P⊥ applied
    for (const auto &q : Q) {
      double dot = 0;
      for (int r = 0; r < n; ++r) dot += q[r] * r0[r];
      for (int r = 0; r < n; ++r) r0[r] -= dot * q[r];
    }
    for (int i = 0; i < m; ++i)
      for (int r = 0; r < n; ++r) g0[i] -= S[i][r] * r0[r];
    const ScoreResult s0 = ScoreTest(ProjectOut(H, g0, m, A, C), false);
    meanT += s0.T / draws, reject += (s0.p < 0.05) / (double)draws;
  }
  check(std::abs(meanT - 2.0) < 0.15, "no effect: mean of T over 4000 draws = k = 2", meanT);
  check(std::abs(reject - 0.05) < 0.015, "no effect: rejection rate at p < 0.05 is 5 %", reject);
  // one-sided: a score below the bound gives no evidence
  Projected neg = ProjectOut(H, g, m, A, {4});
  neg.score[0]  = -std::abs(neg.score[0]);
  const ScoreResult sn = ScoreTest(neg, true);
  check(sn.wrongSign && sn.p == 1.0 && sn.T == 0.0, "one-sided: score towards the bound gives p = 1", sn.p);
  // cosines: a column parallel to another after projection, and an independent one
  std::vector<std::vector<double>> S2 = S;
  for (int r = 0; r < n; ++r) S2[4][r] = 2.0 * S2[3][r] + 0.7 * S2[0][r];
  std::vector<double> H2(m * m, 0.0);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j)
      for (int r = 0; r < n; ++r) H2[i * m + j] += S2[i][r] * S2[j][r];
  const double cpar = ProjectedCosine(H2, m, A, 3, 4), cind = ProjectedCosine(H, m, A, 2, 4);
  check(std::abs(cpar - 1.0) < 1e-10, "projected cosine of columns parallel up to A = 1", cpar);
  check(std::abs(cind) < 0.25, "projected cosine of independent random columns is small", cind);
  // run scan: two lanes of 4 patches (columns 2..9 of a wider S), the signal on lane 1, bins 1..2
  {
    const int                        mp = 10;
    std::vector<std::vector<double>> Sp(mp, std::vector<double>(n));
    for (auto &c : Sp)
      for (double &v : c) v = N(gen);
    std::vector<double> dp(n), Hp(mp * mp, 0.0), gp(mp, 0.0), rp(n);
    for (int r = 0; r < n; ++r) dp[r] = 1.1 * Sp[0][r] + 0.3 * Sp[1][r] + 0.6 * (Sp[7][r] + Sp[8][r]) + 0.3 * N(gen);
    const double JA = LeastSquaresMisfit(Sp, {0, 1}, dp);
    // the residual of the A-fit: d minus its projection on S_A (θ_A from the normal equations)
    std::vector<double> HA(4, 0.0), bA2(2, 0.0), HAi, t(2, 0.0);
    for (int i = 0; i < 2; ++i) {
      for (int j = 0; j < 2; ++j)
        for (int r = 0; r < n; ++r) HA[i * 2 + j] += Sp[i][r] * Sp[j][r];
      for (int r = 0; r < n; ++r) bA2[i] += Sp[i][r] * dp[r];
    }
    Invert(HA, 2, HAi);
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j) t[i] += HAi[i * 2 + j] * bA2[j];
    for (int r = 0; r < n; ++r) rp[r] = t[0] * Sp[0][r] + t[1] * Sp[1][r] - dp[r];
    for (int i = 0; i < mp; ++i) {
      for (int j = 0; j < mp; ++j)
        for (int r = 0; r < n; ++r) Hp[i * mp + j] += Sp[i][r] * Sp[j][r];
      for (int r = 0; r < n; ++r) gp[i] += Sp[i][r] * rp[r];
    }
    const std::vector<int>                        Cp = {2, 3, 4, 5, 6, 7, 8, 9}; // lane 0: positions 0..3, lane 1: 4..7
    const std::vector<std::vector<std::vector<int>>> lanes = {{{0}, {1}, {2}, {3}}, {{4}, {5}, {6}, {7}}, {{0, 4}, {1, 5}, {2, 6}, {3, 7}}};
    const std::vector<RunScore>                   runs  = ScanRuns(ProjectOut(Hp, gp, mp, {0, 1}, Cp), lanes);
    size_t                                        best  = 0;
    for (size_t i = 0; i < runs.size(); ++i)
      if (runs[i].score.T > runs[best].score.T) best = i;
    check(runs.size() == 30 && runs[best].lane == 1 && runs[best].first == 1 && runs[best].last == 2, "run scan: the hidden run (lane 1, bins 1..2) has the largest T", runs[best].score.T);
    std::vector<std::vector<double>> Su = {Sp[0], Sp[1], std::vector<double>(n)};
    for (int r = 0; r < n; ++r) Su[2][r] = Sp[7][r] + Sp[8][r];
    const double drop = JA - LeastSquaresMisfit(Su, {0, 1, 2}, dp);
    check(std::abs(runs[best].score.drop - drop) < 1e-10 * drop, "run scan: T/2 = exact misfit drop of the refit with the run's column", std::abs(runs[best].score.drop - drop) / drop);
    check(std::abs(runs[best].score.gamma[0] - 0.6) < 0.1, "run scan: one-step estimate near the hidden 0.6", runs[best].score.gamma[0]);
  }
  std::printf("%d failed\n", failures);
  return failures ? 1 : 0;
}
