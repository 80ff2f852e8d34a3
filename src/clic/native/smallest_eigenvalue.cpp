// lambda_min of the excitation window's Q without all of its eigenvalues (docs/speed.md).
//
// Eigen's SelfAdjointEigenSolver spends most of a 50 x 50 Q (Panda's window) in the QR sweeps of
// the tridiagonal that find every eigenvalue: in a standalone probe the whole solve took 111 us,
// the tridiagonalisation 26 us of it (docs/speed.md). Only the smallest is needed. From the tridiagonal T (same reduction
// and scaling as Eigen's), one pass of T - x I's pivots gives the number of eigenvalues below x
// (Sturm) and the first two derivatives of log det(T - x I); Laguerre's method from below x
// converges to lambda_1 cubically where it is simple, and a count just above the point it
// stalls at certifies it. Near lambda_1 the derivatives lose accuracy before the count does, so
// a step that lands beyond lambda_1 is followed by counts stepping down (16 times further
// each, then bisection once they reach the lower end); a cluster at lambda_1, where Laguerre
// is linear, turns to bisection. The bracket's target width is 4 eps |lambda_1| + 1e-3 eps |T|;
// the value is within 7e-15 |Q| of numpy's eigvalsh in tests/test_native.py, as accurate as the
// reduction itself (eps |Q|).
#include "kernel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace clic {

namespace {

// the smallest eigenvalue of the symmetric tridiagonal T of diagonal a and squared
// off-diagonal b2 (n >= 1; tnorm bounds |T|)
double smallest_of_tridiagonal(const double* a, const double* b2, int n, double tnorm) {
  if (n == 1) return a[0];
  const double eps = std::numeric_limits<double>::epsilon();
  const double pivmin = std::numeric_limits<double>::min() * std::max(1.0, tnorm * tnorm);
  // T - x I = L D L^T with pivots q_i; with r_i = q_i' / q_i and w_i = r_i', G = -sum r_i =
  // sum_j 1 / (lambda_j - x) and H = -sum w_i = sum_j 1 / (lambda_j - x)^2. Returns the number
  // of negative pivots, the number of eigenvalues below x (a pivot below pivmin counts as one).
  auto pass = [&](double x, double& G, double& H) {
    double q = a[0] - x;
    if (std::fabs(q) < pivmin) q = -pivmin;
    int neg = q < 0;
    double inv = 1.0 / q, r = -inv, w = -r * r;
    G = -r;
    H = -w;
    for (int i = 1; i < n; ++i) {
      const double t = b2[i - 1] * inv;  // b_i^2 / q_{i-1}
      q = a[i] - x - t;
      if (std::fabs(q) < pivmin) q = -pivmin;
      neg += q < 0;
      inv = 1.0 / q;
      const double rn = (t * r - 1.0) * inv;  // q_i' = -1 + t r_{i-1}
      w = t * (w - r * r) * inv - rn * rn;    // q_i'' = t (w_{i-1} - r_{i-1}^2)
      r = rn;
      G -= r;
      H -= w;
    }
    return neg;
  };
  const double floor_tol = 1e-3 * eps * tnorm + pivmin;
  auto tol = [&](double v) { return 4 * eps * std::fabs(v) + floor_tol; };
  // lambda_1 in (x, hi]: no eigenvalue below x (whose G, H are kept), lambda_1 <= min a_i
  double hi = *std::min_element(a, a + n);
  hi += tol(hi);
  double x = 0.0, G = 0.0, H = 0.0;
  if (pass(x, G, H) > 0) {  // not positive definite: from Gershgorin's lower bound
    hi = 0.0;
    x = a[0] - std::sqrt(b2[0]);
    for (int i = 1; i < n; ++i)
      x = std::min(x, a[i] - std::sqrt(b2[i - 1]) - (i + 1 < n ? std::sqrt(b2[i]) : 0.0));
    x -= tol(x);
    while (pass(x, G, H) > 0) x -= std::max(std::fabs(x), floor_tol);
  }
  double last = std::numeric_limits<double>::infinity(), probe = 0.0;
  bool bisect = false, landed = false;
  for (int it = 0; it < 300 && hi - x > tol(hi); ++it) {
    double next = hi;
    if (landed) {  // lambda_1 is below Laguerre's last point: count down from it
      probe = probe > 0 ? 16 * probe : tol(hi);
      next = hi - probe;
      if (!(next > x)) {  // the counts reached x: bisect (x, hi] from here
        landed = false;
        next = hi;
      }
    } else if (!bisect) {  // Laguerre's step, L <= lambda_1 - x
      const double L = n / (G + std::sqrt(std::max(0.0, (n - 1) * (n * H - G * G))));
      next = x + L;
      if (!(L > 1024 * tol(next))) next += tol(next);  // at rounding: a count just above
      else bisect = L > 0.5 * last;                      // linear: a cluster at lambda_1
      last = L;
      landed = next < hi;
      probe = 0.0;
    }
    if (bisect || !(next < hi)) {
      next = x > 0 && hi > 4 * x ? std::sqrt(x * hi) : x + 0.5 * (hi - x);
      landed = false;
    }
    if (!(next > x && next < hi)) break;  // adjacent doubles
    double Gn, Hn;
    if (pass(next, Gn, Hn) > 0) {
      hi = next;
      continue;
    }
    landed = false;
    x = next;
    G = Gn;
    H = Hn;
  }
  return x + 0.5 * (hi - x);
}

}  // namespace

double SmallestEigenvalue::operator()(const Mat& Q) {
  const Index n = Q.rows();
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  double scale = 0.0;  // Q's lower triangle scaled to 1, as SelfAdjointEigenSolver does
  for (Index j = 0; j < n; ++j) {
    if (!Q.col(j).tail(n - j).allFinite()) return std::numeric_limits<double>::quiet_NaN();
    scale = std::max(scale, Q.col(j).tail(n - j).cwiseAbs().maxCoeff());
  }
  if (scale == 0.0) return 0.0;
  scaled = Q / scale;
  tri.compute(scaled);
  d = tri.diagonal();
  e2 = tri.subDiagonal().cwiseAbs2();
  double tnorm = 0.0;  // max row sum of |T|
  for (Index i = 0; i < n; ++i)
    tnorm = std::max(tnorm, std::fabs(d[i]) + (i ? std::sqrt(e2[i - 1]) : 0.0) +
                                (i + 1 < n ? std::sqrt(e2[i]) : 0.0));
  return scale * smallest_of_tridiagonal(d.data(), e2.data(), int(n), tnorm);
}

}  // namespace clic
