// ifsi — analytic expressions of space and time (thin wrapper around muparser).
//
// An Expression is a scalar function f(x, y, z, t) given as a string, typically
// read from a PETSc option, e.g.
//
//   -bc_inlet_pressure "2e4*(t<=0.005)"              pressure pulse of 5 ms
//   -bc_inlet_velocity "4*30*(0.25-y^2)*sin(pi*t/0.3)"  parabolic, 30 cm/s peak
//   (only x y z t are variables: a symbol such as U must be written as its
//   number, or substituted into the string by the caller before parsing)
//   -ic_pressure       "1e3*exp(-((x-1)/0.2)^2)"
//   -bc_inlet_pressure "t < 0.003 ? 1e4*sin(pi*t/0.003) : 0"
//
// Syntax (muparser 2.3):
//   variables   x y z t       (only these; any other name is an error)
//   constants   pi, _pi (3.14159...), _e (2.71828...); numbers like 2e4, 1.5E-3
//   operators   + - * / ^ (power), unary -, comparisons < <= > >= == != (give
//               1 or 0), logical && ||, ternary  cond ? a : b
//   functions   sin cos tan asin acos atan sinh cosh tanh asinh acosh atanh
//               exp ln log (= ln) log2 log10 sqrt abs sign rint
//               min(a,b,...) max(a,b,...) sum(...) avg(...)
//               step(s) = (s >= 0 ? 1 : 0)     (Heaviside, step(0) = 1)
//   Precedence (checked with muparser 2.3.3): -2^2 = -4, 2^3^2 = 512 (^ is
//   right-associative); parenthesise when in doubt, e.g. -(x^2).
//   Only a single expression is allowed (no comma-separated lists).
//
// Copy/move: muparser binds variables by address, so the variables and the
// parser live together on the heap (unique_ptr); a move keeps the addresses,
// a copy re-parses the text.  Evaluation is const but writes the bound
// variables (mutable state), hence one Expression must not be evaluated
// concurrently from several threads (copy it per thread instead).
#pragma once

#include <memory>
#include <string>

namespace ifsi {

class Expression {
public:
  // Default: the constant 0 (text "0").
  Expression();

  // Parse `text`. Throws std::invalid_argument (one-line message naming
  // `what`, the text and muparser's diagnostic) on syntax errors, unknown
  // variables/functions, or more than one comma-separated result.
  static Expression parse(const std::string &text, const std::string &what);

  // Convenience: the constant expression with value v.
  static Expression constant(double v);

  Expression(const Expression &other);
  Expression &operator=(const Expression &other);
  Expression(Expression &&other) noexcept;
  Expression &operator=(Expression &&other) noexcept;
  ~Expression();

  // Evaluate. Throws std::runtime_error if muparser fails at evaluation time
  // or if *this was moved from.
  double operator()(double x, double y, double z, double t) const;

  const std::string &text() const { return text_; }

  // True if the expression uses x, y or z (i.e. may vary in space).
  bool dependsOnSpace() const { return dependsOnSpace_; }
  // True if the expression uses t.
  bool dependsOnTime() const { return dependsOnTime_; }

private:
  struct State;
  explicit Expression(std::unique_ptr<State> s, std::string text, bool space,
                      bool time);

  std::unique_ptr<State> state_;
  std::string text_;
  bool dependsOnSpace_ = false;
  bool dependsOnTime_ = false;
};

} // namespace ifsi
