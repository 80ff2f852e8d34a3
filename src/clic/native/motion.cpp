// The desired motion in the kernel (kernel.hpp, struct Motion): clic.control.trajectory's
// SumOfSines, PaperTrajectory, Phased and Sum, each as its __call__ computes it. The sums run in
// another order than numpy's matrix product, so values agree with Python to rounding
// (tests/test_motion.py), not bit for bit.
#include "kernel.hpp"

#include <cmath>

namespace clic {

Motion Motion::sines(Vec center, Mat a0, Mat a1, Mat a2, Mat w, Mat phase) {
  const Index n = center.size(), K = a0.cols();
  for (const Mat* m : {&a0, &a1, &a2, &w, &phase})
    if (m->rows() != n || m->cols() != K || K < 1)
      throw std::invalid_argument("kernel motion: the sines' coefficients must be (n, K) arrays, "
                                  "K >= 1, with n = center's size");
  Motion m;
  m.kind = SINES;
  m.n = int(n);
  m.center = std::move(center);
  m.a0 = std::move(a0); m.a1 = std::move(a1); m.a2 = std::move(a2);
  m.w = std::move(w); m.phase = std::move(phase);
  if (!(m.center.allFinite() && m.a0.allFinite() && m.a1.allFinite() && m.a2.allFinite() &&
        m.w.allFinite() && m.phase.allFinite()))
    throw NonFiniteError("kernel motion: the sines' coefficients hold non-finite values");
  return m;
}

Motion Motion::paper() {
  Motion m;
  m.kind = PAPER;
  m.n = 2;
  return m;
}

Motion Motion::phased(Motion first, Motion second, double t_switch, double blend) {
  if (first.n != second.n)
    throw std::invalid_argument("kernel motion: the two phases move " + std::to_string(first.n) +
                                " and " + std::to_string(second.n) + " joints");
  if (!(std::isfinite(t_switch) && blend > 0.0))  // blend = +inf: Phased stays in first
    throw std::invalid_argument("kernel motion: t_switch must be finite and blend > 0");
  Motion m;
  m.kind = PHASED;
  m.n = first.n;
  m.t_switch = t_switch;
  m.blend = blend;
  m.parts.push_back(std::move(first));
  m.parts.push_back(std::move(second));
  m.scratch.resize(6 * m.n);
  return m;
}

Motion Motion::sum(Motion first, Motion second) {
  if (first.n != second.n)
    throw std::invalid_argument("kernel motion: the task moves " + std::to_string(first.n) +
                                " joints and the dither " + std::to_string(second.n));
  Motion m;
  m.kind = SUM;
  m.n = first.n;
  m.parts.push_back(std::move(first));
  m.parts.push_back(std::move(second));
  m.scratch.resize(3 * m.n);
  return m;
}

void Motion::at(double t, Vec& q, Vec& dq, Vec& ddq) const {
  if (!std::isfinite(t))
    throw NonFiniteError("the desired motion at t = " + std::to_string(t) +
                         ": the time must be finite");
  q.resize(n); dq.resize(n); ddq.resize(n);
  eval(t, q.data(), dq.data(), ddq.data());
}

void Motion::eval(double t, double* q, double* dq, double* ddq) const {
  switch (kind) {
    case SINES: {
      const Index K = a0.cols();
      for (Index j = 0; j < n; ++j) {
        double s0 = 0.0, s1 = 0.0, s2 = 0.0;
        for (Index k = 0; k < K; ++k) {
          const double arg = w(j, k) * t + phase(j, k), s = std::sin(arg), c = std::cos(arg);
          s0 += a0(j, k) * s;
          s1 += a1(j, k) * c;
          s2 += a2(j, k) * s;
        }
        q[j] = center[j] + s0;
        dq[j] = s1;
        ddq[j] = s2;
      }
      return;
    }
    case PAPER: {  // q_d1 = 0.2 + 0.5 cos(pi t / 5), q_d2 = 0.2 + 0.5 sin(pi t / 5)
      const double w5 = M_PI / 5, c = std::cos(w5 * t), s = std::sin(w5 * t);
      q[0] = 0.2 + 0.5 * c; q[1] = 0.2 + 0.5 * s;
      dq[0] = -0.5 * w5 * s; dq[1] = 0.5 * w5 * c;
      ddq[0] = -0.5 * (w5 * w5) * c; ddq[1] = -0.5 * (w5 * w5) * s;
      return;
    }
    case SUM: {
      parts[0].eval(t, q, dq, ddq);
      double* b = scratch.data();
      parts[1].eval(t, b, b + n, b + 2 * n);
      for (int j = 0; j < n; ++j) { q[j] += b[j]; dq[j] += b[n + j]; ddq[j] += b[2 * n + j]; }
      return;
    }
    case PHASED: {
      if (t <= t_switch) return parts[0].eval(t, q, dq, ddq);  // Phased.__call__'s fast paths
      if (t >= t_switch + blend) return parts[1].eval(t, q, dq, ddq);
      double *qa = scratch.data(), *dqa = qa + n, *ddqa = dqa + n, *qb = ddqa + n, *dqb = qb + n,
             *ddqb = dqb + n;
      parts[0].eval(t, qa, dqa, ddqa);
      parts[1].eval(t, qb, dqb, ddqb);
      // _smoothstep: s(u) = u^3 (10 - 15 u + 6 u^2) on [0, 1] and its derivatives
      const double u = std::min(std::max((t - t_switch) / blend, 0.0), 1.0);
      const double s = std::pow(u, 3) * (10 - 15 * u + 6 * (u * u));
      const double ds = 30 * (u * u) * ((1 - u) * (1 - u)) / blend;
      const double dds = 60 * u * (1 - u) * (1 - 2 * u) / (blend * blend);
      for (int j = 0; j < n; ++j) {
        const double dqab = qb[j] - qa[j];
        q[j] = (1 - s) * qa[j] + s * qb[j];
        dq[j] = (1 - s) * dqa[j] + s * dqb[j] + ds * dqab;
        ddq[j] = (1 - s) * ddqa[j] + s * ddqb[j] + 2 * ds * (dqb[j] - dqa[j]) + dds * dqab;
      }
      return;
    }
  }
}

}  // namespace clic
