// The CLIC controller: clic.control.clic.CLIC with clic.control.impedance.ReferenceGenerator,
// clic.control.filters.FirstOrder and clic.control.excitation.{SlidingWindow, Excitation}.
#include <Eigen/Eigenvalues>

#include <cmath>
#include <limits>

#include "kernel.hpp"

namespace clic {

const Layout TELEMETRY = {
    {"q_r", 'n', Q_R}, {"dq_r", 'n', DQ_R}, {"theta_hat", 'p', THETA_HAT}, {"e2", 'n', E2},
    {"beta", 'n', BETA}, {"e_p", 'p', E_P}, {"lambda_min", '1', LAMBDA_MIN}, {"T_e", '1', T_E},
    {"rearms", '1', REARMS}};

int part_size(char size, int n, int p) {
  return size == 'n' ? n : size == 'p' ? p : size == '3' ? 3 : 1;
}

int width(const Layout& layout, int n, int p) {
  int w = 0;
  for (const auto& f : layout) w += part_size(f.size, n, p);
  return w;
}

std::vector<int> offsets(const Layout& layout, int n, int p) {
  std::vector<int> at(layout.size());
  int o = 0;
  for (const auto& f : layout) {
    at.at(f.id) = o;
    o += part_size(f.size, n, p);
  }
  return at;
}

Clic::Clic(Robot* robot, ClicConstants constants)
    : r(robot), n(robot->n), p((int)constants.T.cols()), pb(robot->M.pb), k(std::move(constants)) {
  if (k.T.rows() != pb || k.k2.size() != n || k.md.size() != n || k.bd.size() != n ||
      k.kd.size() != n || k.theta0.size() != p || k.Phi.rows() != 2 * n || k.Phi.cols() != 2 * n ||
      k.G0.rows() != 2 * n || k.G0.cols() != n || k.G1.rows() != 2 * n || k.G1.cols() != n ||
      k.window < 1 || k.stride < 1)
    throw std::invalid_argument("kernel CLIC: constants of the wrong size");
  T_identity = pb == p && k.T.isIdentity(0.0);
  Wbuf.assign(k.window + 1, Mat::Zero(n, p));
  ybuf.assign(k.window + 1, Vec::Zero(n));
  Yb.resize(n, pb); Ypb.resize(n, pb); Yob.resize(n, pb);
  reset_state();
}

void Clic::reset_state() {
  theta = k.theta0;
  theta_logged = theta;
  ticks = 0; has_Te = false; Te = 0.0; lambda_min = 0.0; lambda_e = 0.0;
  Qe = Mat::Zero(p, p);
  Ne = Vec::Zero(p);
  rearms.clear();
  residual = 0.0;
  restart_window();
  lu_valid = false;
  has_u = false;
  bf_started = false;
  bf_var = 0.0;
  e2 = Vec::Zero(n); beta = Vec::Zero(n); e_p = Vec::Zero(p);
  state = Vec::Zero(2 * n);
}

// a new, empty sliding window (SlidingWindow(...) anew)
void Clic::restart_window() {
  count = 0;
  SQ = Mat::Zero(p, p); Q = SQ; Ffirst = SQ; F_new = SQ; F_next = SQ;
  SN = Vec::Zero(p); N = SN; Gfirst = SN; G_new = SN;
  for (auto& w : Wbuf) w.setZero();
  for (auto& y : ybuf) y.setZero();
}

void Clic::xi_of(const Vec& qd, const Vec& dqd, const Vec& ddqd, const Vec& tau_e, Vec& out) const {
  out = ddqd + (k.bd.cwiseProduct(dqd) + k.kd.cwiseProduct(qd) + tau_e).cwiseQuotient(k.md);
}

// CLIC._regressors_for_W: Y_p T and Z = (Y_o - alpha Y_p) T
void Clic::regressors_for_W(const Vec& dq) {
  r->momentum_remaining(dq, Ypb, Yob);
  if (T_identity) {
    Yp = Ypb;
    Z = Yob - k.alpha * Ypb;
  } else {
    Yp.noalias() = Ypb * k.T;
    Z.noalias() = (Yob - k.alpha * Ypb) * k.T;
  }
}

void Clic::reset(const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd, const Vec& dqd,
                 const Vec& ddqd) {
  reset_state();
  state << q, dq;
  if (cart) cart->update(qd, dqd, ddqd, tau_e, q, dq, true);
  else xi_of(qd, dqd, ddqd, tau_e, xi);
  r->at(q);
  regressors_for_W(dq);
  lpZ = -k.alpha * Yp;
  lpy = Vec::Zero(n);
  Zprev = Z;
  tau_prev = tau_e;
  started = true;
}

// The lower triangle of F = W^T W (Add: F += W^T W) for W (n x p), without Eigen's packing for a
// depth of n (a few rows): entry (i, j) is W's column i times column j summed over W's rows k =
// 0..n-1 in order from +0, and then stored or added. With SSE2 packets and no FMA (the default
// build) that is the order of Eigen's rankUpdate for n <= 7 (its kernel peels the depth by 8;
// checked on random W up to p = 140), so for those robots the window is bitwise what rankUpdate
// gave; with AVX or FMA (-march=native) Eigen's order differs already from n = 4. F's rows (W's
// columns) go in blocks of four SIMD packets, two of F's columns at a time.
template <bool Add>
void gram_lower(const Mat& W, Mat& Wt, Mat& F) {
  using namespace Eigen::internal;
  using Packet = packet_traits<double>::type;
  constexpr Index PS = packet_traits<double>::size, R = 4 * PS;  // rows per block
  const Index n = W.rows(), p = W.cols();
  Wt = W.transpose();
  const double* T = Wt.data();  // T[i + k p] = W(k, i)
  auto put = [](double* f, double s) { if (Add) *f += s; else *f = s; };
  for (Index j = 0; j < p; j += 2) {
    const bool two = j + 1 < p;
    double* f0 = F.col(j).data();
    double* f1 = two ? F.col(j + 1).data() : nullptr;
    const Index jj = two ? j + 1 : j;  // the second column (row j + 1 is its diagonal)
    double s = 0.0;
    for (Index k = 0; k < n; ++k) s += T[j + k * p] * T[j + k * p];
    put(f0 + j, s);
    Index i = j + 1;
    for (; i + R <= p; i += R) {
      Packet a0 = pset1<Packet>(0.0), a1 = a0, a2 = a0, a3 = a0, b0 = a0, b1 = a0, b2 = a0, b3 = a0;
      for (Index k = 0; k < n; ++k) {
        const double* t = T + i + k * p;
        const Packet w0 = ploadu<Packet>(t), w1 = ploadu<Packet>(t + PS),
                     w2 = ploadu<Packet>(t + 2 * PS), w3 = ploadu<Packet>(t + 3 * PS),
                     x = pset1<Packet>(T[j + k * p]), y = pset1<Packet>(T[jj + k * p]);
        a0 = padd(a0, pmul(w0, x)); a1 = padd(a1, pmul(w1, x));
        a2 = padd(a2, pmul(w2, x)); a3 = padd(a3, pmul(w3, x));
        b0 = padd(b0, pmul(w0, y)); b1 = padd(b1, pmul(w1, y));
        b2 = padd(b2, pmul(w2, y)); b3 = padd(b3, pmul(w3, y));
      }
      double a[R], b[R];
      pstoreu(a, a0); pstoreu(a + PS, a1); pstoreu(a + 2 * PS, a2); pstoreu(a + 3 * PS, a3);
      pstoreu(b, b0); pstoreu(b + PS, b1); pstoreu(b + 2 * PS, b2); pstoreu(b + 3 * PS, b3);
      for (Index r = 0; r < R; ++r) put(f0 + i + r, a[r]);
      if (two) for (Index r = 0; r < R; ++r) put(f1 + i + r, b[r]);
    }
    for (; i < p; ++i) {
      double a = 0.0, b = 0.0;
      for (Index k = 0; k < n; ++k) {
        a += T[i + k * p] * T[j + k * p];
        b += T[i + k * p] * T[jj + k * p];
      }
      put(f0 + i, a);
      if (two) put(f1 + i, b);
    }
  }
}
template void gram_lower<false>(const Mat&, Mat&, Mat&);
template void gram_lower<true>(const Mat&, Mat&, Mat&);

// SlidingWindow.push. Q, SQ, F are symmetric: only their lower triangles are kept (F_new, the new
// oldest F_next and, once per window, the exact sums from gram_lower); Q_e is stored whole when it
// is frozen. SQ's and Q's updates are one pass over the triangle, each entry's arithmetic that of
// the separate passes: SQ = (SQ - F_left) + F_new, with F_left the oldest sample's F before this
// push, then Q = dt (SQ - 0.5 (F_oldest + F_new)), with F_oldest the oldest's after it.
void Clic::window_push(const Mat& Wk, const Vec& yk) {
  const int slots = k.window + 1;
  const int slot = (int)(count % slots);
  const bool slide = count > k.window;  // the oldest sample leaves the sums
  gram_lower<false>(Wk, Wt, F_new);
  G_new.noalias() = Wk.transpose() * yk;
  if (slide) SN -= Gfirst;
  Wbuf[slot] = Wk;
  ybuf[slot] = yk;
  SN += G_new;
  count += 1;
  const bool resum = count % slots == 0;
  if (resum) {  // once per window: exact sums
    SQ.setZero();
    SN.setZero();
    for (int j = 0; j < slots; ++j) {
      gram_lower<true>(Wbuf[j], Wt, SQ);
      SN.noalias() += Wbuf[j].transpose() * ybuf[j];
    }
  }
  const Index P = SQ.rows();
  if (count == 1) {  // (no resummation here: window >= 1, so there are at least two slots)
    for (Index j = 0; j < P; ++j)
      for (Index i = j; i < P; ++i) SQ(i, j) += F_new(i, j);
    Ffirst = F_new;
    Gfirst = G_new;
    Q.setZero();
    N.setZero();
    return;
  }
  const bool next = count > k.window;  // the oldest changes
  if (next) {
    const int first = (int)(count % slots);
    gram_lower<false>(Wbuf[first], Wt, F_next);
    Gfirst.noalias() = Wbuf[first].transpose() * ybuf[first];
  }
  const Mat& oldest = next ? F_next : Ffirst;  // the oldest sample's F after this push
  const double dt = k.dt;
  for (Index j = 0; j < P; ++j) {
    const double *left = Ffirst.col(j).data(), *fn = F_new.col(j).data(),
                 *fo = oldest.col(j).data();  // left: the F that leaves the sums when sliding
    double *sq = SQ.col(j).data(), *q = Q.col(j).data();
    for (Index i = j; i < P; ++i) {
      if (!resum) sq[i] = slide ? (sq[i] - left[i]) + fn[i] : sq[i] + fn[i];
      q[i] = dt * (sq[i] - 0.5 * (fo[i] + fn[i]));
    }
  }
  if (next) Ffirst.swap(F_next);
  N = k.dt * (SN - 0.5 * (Gfirst + G_new));
}

// Excitation._exceeds: whether Q - level I has a Cholesky factor, stopped at the first pivot
// that is not positive. That pivot's Schur complement gives x = [-A11^-1 a; 1] with
// x^T (Q - level I) x = pivot <= 0, a certificate that lambda_min(Q) <= level; while the window
// slides, the next ticks first try it, O(p^2), and only factorise when it no longer holds by
// more than the quadratic form's rounding (the verdict is the factorisation's)
bool Clic::exceeds(double level) {
  const Eigen::Index P = Q.rows();
  Profile& prof = profile();
  ++prof.te_tests;
  if (cert.size() == P) {
    // |fl(x^T A x) - x^T A x| <= (P + 2) eps |x|^T |A| |x| (A = Q - level I), and Q is a sum of
    // W^T W: |Q_ij| <= sqrt(Q_ii Q_jj), so |x|^T |Q| |x| <= (sum_i |x_i| sqrt(Q_ii))^2
    const double quad = cert.dot(Q.selfadjointView<Eigen::Lower>() * cert) - level * cert.squaredNorm();
    const double root = cert.cwiseAbs().dot(Q.diagonal().cwiseMax(0.0).cwiseSqrt());
    const double bound = root * root + std::abs(level) * cert.squaredNorm();
    if (quad < -4.0 * double(P + 2) * std::numeric_limits<double>::epsilon() * bound) {
      ++prof.te_certified;
      return false;
    }
  }
  Qshift = Q.selfadjointView<Eigen::Lower>();  // its lower triangle becomes L, column by column
  Qshift.diagonal().array() -= level;
  for (Eigen::Index j = 0; j < P; ++j) {
    double d = Qshift(j, j);
    if (j) d -= Qshift.row(j).head(j).squaredNorm();
    if (!(d > 0.0)) {  // A11 = L11 L11^T, row j of L holds L11^-1 a: x = [-L11^-T (L11^-1 a); 1]
      cert.setZero(P);
      cert[j] = 1.0;
      if (j) {
        cert.head(j) = Qshift.topLeftCorner(j, j).triangularView<Eigen::Lower>().transpose()
                           .solve(Vec(Qshift.row(j).head(j).transpose()));
        cert.head(j) = -cert.head(j);
      }
      if (!cert.allFinite()) cert.resize(0);
      return false;
    }
    const double l = std::sqrt(d);
    Qshift(j, j) = l;
    if (j + 1 < P) {
      if (j) Qshift.col(j).tail(P - j - 1).noalias() -=
          Qshift.bottomLeftCorner(P - j - 1, j) * Qshift.row(j).head(j).transpose();
      Qshift.col(j).tail(P - j - 1) /= l;
    }
  }
  return true;
}

// Excitation.push
void Clic::excitation_push(double t, const Mat& Wk, const Vec& yk) {
  window_push(Wk, yk);
  ticks += 1;
  const bool full = count > k.window;
  const bool searching = !has_Te || k.rule_max;
  if (!(searching && full) && (ticks % k.stride)) return;
  // a search tick: Excitation._exceeds, a Cholesky instead of eig
  if (ticks % k.stride && !exceeds(std::max(k.rho, lambda_e))) return;
  ++profile().eigensolves;
  lambda_min = smallest(Q);
  if (full && lambda_min >= k.rho && (!has_Te || (k.rule_max && lambda_min > lambda_e))) {
    has_Te = true;
    Te = t;
    Qe = Q.selfadjointView<Eigen::Lower>();
    Ne = N;
    lambda_e = lambda_min;
    if (k.relearn > 0) theta_e = Qe.partialPivLu().solve(Ne);
    return;
  }
  // Excitation.push: the re-learning rule (docs/design.md section 7)
  if (k.relearn > 0 && has_Te && full && ticks % k.stride == 0) {
    const Vec res = N - Q.selfadjointView<Eigen::Lower>() * theta_e;
    residual = res.norm() / std::max(N.norm(), std::numeric_limits<double>::min());
    if (residual > k.relearn) {
      rearms.push_back(t);
      has_Te = false;
      Qe.setZero();
      Ne.setZero();
      lambda_e = 0.0;
      restart_window();
    }
  }
}

void Clic::step(double t, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
                const Vec& dqd, const Vec& ddqd, Vec& u) {
  Section whole(Profile::CONTROLLER);
  theta_logged = theta;  // the log holds the estimate before this tick's update
  if (has_u && cart) {  // CartesianReference.update
    cart->update(qd, dqd, ddqd, tau_e, q, dq, false);
  } else if (has_u) {  // ReferenceGenerator.advance: Phi state + G0 xi + G1 (xi_next - xi)
    xi_of(qd, dqd, ddqd, tau_e, xi_next);
    dxi = xi_next - xi;
    st_next.noalias() = k.Phi * state;
    st_next.noalias() += k.G0 * xi;
    st_next.noalias() += k.G1 * dxi;
    state.swap(st_next);
    xi.swap(xi_next);
  }
  if (cart) state << cart->q_r, cart->dq_r;
  const auto q_r = state.head(n), dq_r = state.tail(n);
  if (cart) ddq_r = cart->ddq_r;
  else ddq_r = xi - (k.kd.cwiseProduct(q_r) + k.bd.cwiseProduct(dq_r)).cwiseQuotient(k.md);
  e1 = q_r - q;
  de1 = dq_r - dq;
  e2 = de1 + k.k1 * e1;
  r->at(q);
  {
    Section s(Profile::REGRESSOR);
    phi1 = ddq_r + k.k1 * de1;
    phi2 = dq + e2;
    r->regressor(dq, phi1, phi2, Yb);
  }
  if (T_identity) Y = Yb; else Y.noalias() = Yb * k.T;
  if (!k.encourage) {
    beta = tau_e;
  } else if (!k.beta_filtered) {
    const double s = e2.dot(tau_e);
    if (s >= 0.0) beta = (1.0 - std::tanh(s / k.eps)) * tau_e; else beta = tau_e;
  } else {  // CLIC.interaction
    if (!bf_started) {
      bf_e = e2;
      bf_t = tau_e;
      bf_var = 0.0;
      bf_started = true;
    } else {
      bf_e = k.beta_a * bf_e + (1.0 - k.beta_a) * e2;
      bf_t = k.beta_a * bf_t + (1.0 - k.beta_a) * tau_e;
    }
    const double s = bf_e.dot(bf_t), hf = e2.dot(tau_e) - s;
    bf_var = (1.0 - k.noise_w) * bf_var + k.noise_w * (hf * hf);
    // noise_deadzone: kappa sigma of the filtered s, (1 - a) / (1 + a) of the white variance
    const double d = k.beta_deadzone
        ? k.beta_kappa * std::sqrt(bf_var * (1.0 - k.beta_a) / (1.0 + k.beta_a)) : 0.0;
    const double x = s - d;
    if (x >= 0.0) beta = (1.0 - std::tanh(x / k.eps)) * tau_e; else beta = tau_e;
  }
  Ytheta.noalias() = Y * theta;
  u = k.k2.cwiseProduct(e2) + Ytheta - beta;
  // CLIC._filters
  Section filtered(Profile::FILTERED);
  regressors_for_W(dq);
  if (has_u) {
    lpZ *= k.decay;
    lpZ += k.b0 * Zprev + k.b1 * Z;
    lpy *= k.decay;
    lpy += k.b_zoh * u_prev;
    lpy += k.b0 * tau_prev + k.b1 * tau_e;
  }
  Zprev = Z;
  tau_prev = tau_e;
  W = k.alpha * Yp + lpZ;
  const size_t armed = rearms.size();
  {
    Section s(Profile::WINDOW);
    excitation_push(t, W, lpy);
  }
  if (rearms.size() != armed) {  // re-armed: the filters restart at rest too (CLIC._filters)
    lpZ = -k.alpha * Yp;
    lpy.setZero();
  }
  if (has_Te) {  // Ne - Qe theta, as Eigen evaluates it (Ne, then the product subtracted)
    e_p = Ne;
    e_p.noalias() -= Qe * theta;
  } else {
    e_p.setZero();
  }
  // CLIC._update
  Section update(Profile::UPDATE);
  const double stp = k.dt * k.gamma;
  grad.noalias() = Y.transpose() * e2;
  if (!has_Te || k.k_p == 0.0) {
    theta += stp * grad;
  } else {
    // CLICGains.composite_weight: k_p from the rate asked of the parameter error, if any
    const double kp = k.rate > 0.0 ? k.rate / (k.gamma * lambda_e) : k.k_p;
    if (!lu_valid || lu_key != Te) {
      lu.compute(Mat::Identity(p, p) + stp * kp * Qe);
      lu_valid = true;
      lu_key = Te;
    }
    // the right-hand side first: lu.solve applies the row permutation in place, so a
    // right-hand side that reads theta would alias it once the LU pivots (large gamma k_p)
    rhs = theta + stp * (grad + kp * Ne);
    theta = lu.solve(rhs);
  }
  u_prev = u;
  has_u = true;
}

// CLIC.torque_applied: the torque that acted over the period just commanded replaces the command
// in y = LP[u + tau_e] (learn_from = "applied"); ignored otherwise
void Clic::applied(const Vec& u) {
  if (u.size() != n) throw std::invalid_argument("applied torque of the wrong size");
  if (!u.allFinite()) throw NonFiniteError("the applied torque holds non-finite values " + vec_str(u));
  if (k.learn_applied && has_u) u_prev = u;
}

void Clic::set_theta(const Vec& theta_new) {
  if (theta_new.size() != p) throw std::invalid_argument("theta_hat of the wrong size");
  if (!theta_new.allFinite()) throw NonFiniteError("theta_hat holds non-finite values");
  theta = theta_new;
}

// one telemetry row, in the order of TELEMETRY
void Clic::telemetry(double* out) const {
  for (const auto& f : TELEMETRY) {
    switch (f.id) {
      case Q_R: Eigen::Map<Vec>(out, n) = state.head(n); break;
      case DQ_R: Eigen::Map<Vec>(out, n) = state.tail(n); break;
      case THETA_HAT: Eigen::Map<Vec>(out, p) = theta_logged; break;
      case E2: Eigen::Map<Vec>(out, n) = e2; break;
      case BETA: Eigen::Map<Vec>(out, n) = beta; break;
      case E_P: Eigen::Map<Vec>(out, p) = e_p; break;
      case LAMBDA_MIN: *out = lambda_min; break;
      case T_E: *out = has_Te ? Te : std::numeric_limits<double>::quiet_NaN(); break;
      case REARMS: *out = (double)rearms.size(); break;
    }
    out += part_size(f.size, n, p);
  }
}

}  // namespace clic
