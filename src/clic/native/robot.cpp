// The robot model in independent coordinates: clic.model.description.RobotModel (Model) and clic.model.state.Robot
// with clic.model.closure.ClosureSet (Robot: one state).
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "kernel.hpp"

namespace clic {

const char* const Profile::NAMES[Profile::COUNT] = {
    "assembly", "regressor", "filtered_regressor", "window", "update", "controller", "world",
    "plant", "loop"};

Profile& profile() {
  thread_local Profile p;
  return p;
}

std::string vec_str(const Vec& v) {
  std::ostringstream s;
  s.precision(4);
  s << "[";
  for (Index i = 0; i < v.size(); ++i) s << (i ? " " : "") << v[i];
  s << "]";
  return s.str();
}

Model::Model(const std::string& text, int n_, std::vector<int> ind_, std::vector<int> pas_,
             std::vector<int> rev_, std::vector<std::pair<int, int>> pairs_, const Vec& damping_,
             const Vec& coulomb_, const Vec& offset_, double v_c_, std::vector<int> fric_,
             std::vector<int> kinds_, std::vector<int> ii_, std::vector<int> fi_,
             std::vector<int> ai_, const Tolerances& tol_, const Vec& q0_, const Vec& x0_,
             const Mat& S0_)
    : model(pin::model_from_string(text)), n(n_), nv(model.nv), ind(std::move(ind_)),
      pas(std::move(pas_)), rev(std::move(rev_)), pairs(std::move(pairs_)), damping(damping_),
      coulomb(coulomb_), offset(offset_), v_c(v_c_), fric(std::move(fric_)),
      kinds(std::move(kinds_)), ii(std::move(ii_)), fi(std::move(fi_)), ai(std::move(ai_)),
      tol(tol_), q0(q0_), x0(x0_), S0(S0_) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("kernel model: " + what); };
  if ((int)ind.size() != n || damping.size() != nv || coulomb.size() != nv ||
      offset.size() != nv || x0.size() != nv || q0.size() != n || S0.rows() != nv || S0.cols() != n)
    bad("sizes do not match the Pinocchio model");
  if (!(v_c > 0) || !std::isfinite(v_c)) bad("v_c must be finite and > 0");
  for (int k : kinds) if (k < 0 || k > 2) bad("a friction term code is out of range");
  for (int j : ai) if (j < 0 || j >= (int)fric.size()) bad("an armature column is out of range");
  has_coulomb = coulomb.cwiseAbs().maxCoeff() > 0;
  has_offset = offset.cwiseAbs().maxCoeff() > 0;
  for (int j : ind) if (j < 0 || j >= nv) bad("an independent index is out of range");
  for (int j : pas) if (j < 0 || j >= nv) bad("a passive index is out of range");
  for (int j : rev) if (j < 0 || j >= nv) bad("a revolute index is out of range");
  for (int j : fric) if (j < 0 || j >= nv) bad("a friction index is out of range");
  for (auto [a, b] : pairs)
    if (a < 0 || a >= model.nframes || b < 0 || b >= model.nframes) bad("a closure frame is out of range");
  for (int j : fi)
    if (j < 0 || j >= (int)(fric.size() * kinds.size())) bad("a friction column is out of range");
  for (int j : ii) if (j < 0 || j >= 10 * (model.njoints - 1)) bad("an inertial column is out of range");
  closed = !pairs.empty();
  identity = !closed && n == nv;
  for (int k = 0; identity && k < n; ++k) identity = ind[k] == k;
  pb = (int)(ii.size() + fi.size() + ai.size());
  axis.assign(model.njoints, -1);
  velocity_only = true;
  for (int j = 1; j < model.njoints; ++j) {
    axis[j] = pin::axis_component(model, j);
    velocity_only = velocity_only && axis[j] >= 0;
  }
}

void Model::check_frame(int fid) const {
  if (fid < 0 || fid >= model.nframes) {
    std::ostringstream s;
    s << "frame id " << fid << " is not in the model (ids 0.." << model.nframes - 1 << ")";
    throw FrameNotFoundError(s.str());
  }
}

Robot::Robot(std::shared_ptr<const Model> model_)
    : mp(std::move(model_)), M(*mp), model(M.model), data(M.model), n(M.n), nv(M.nv) {
  const Index m3 = 3 * (Index)M.pairs.size(), np = (Index)M.pas.size();
  Jc.resize(m3, nv);
  tg_Jp.resize(m3, np);
  tg_Jq.resize(m3, n);
  tg_Sp.resize(np, n);
  tg_Sprev.resize(np, n);
  Jtmp = Matrix6x::Zero(6, nv);
  c.resize(m3);
  gam.resize(m3);
  zero_v = Vec::Zero(nv);
  a.q = M.q0;
  a.x = M.x0;
  a.S = M.S0;
  // the SVD factors of the reference assembly (for the acceleration bias), solved again here
  if (M.closed) {
    if (!solve(M.q0, M.x0, &M.S0)) throw AssemblyError("the reference assembly does not solve");
    a = b;
  }
  ref = a;
}

// -- closure (ClosureSet) ----------------------------------------------------------------------
void Robot::residual() {
  for (size_t k = 0; k < M.pairs.size(); ++k)
    c.segment<3>(3 * k) = data.oMf[M.pairs[k].first].translation() -
                          data.oMf[M.pairs[k].second].translation();
}

// ClosureSet.size: the largest coordinate of a closure point
double Robot::size() const {
  double s = 0.0;
  for (auto [p, q] : M.pairs)
    s = std::max({s, data.oMf[p].translation().cwiseAbs().maxCoeff(),
                  data.oMf[q].translation().cwiseAbs().maxCoeff()});
  return s;
}

// what residual(), size() and jacobian() read at x: the joint placements and Jacobians (forward
// kinematics included) and the closure points' frames only
void Robot::closure_pass(const Vec& x) {
  pin::joint_jacobians(model, data, x);
  for (auto [p, c] : M.pairs) {
    pin::update_frame_placement(model, data, p);
    pin::update_frame_placement(model, data, c);
  }
}

void Robot::jacobian(bool pinocchio_call) {
  Jc.setZero();
  if (!pinocchio_call && model.mimicking_joints.empty()) {  // the rows from data.J directly
    for (size_t k = 0; k < M.pairs.size(); ++k) {
      pin::frame_point_jacobian(model, data, M.pairs[k].first, false, Jc.middleRows<3>(3 * k));
      pin::frame_point_jacobian(model, data, M.pairs[k].second, true, Jc.middleRows<3>(3 * k));
    }
    return;
  }
  for (size_t k = 0; k < M.pairs.size(); ++k) {
    Jtmp.setZero();
    pin::frame_jacobian_lwa(model, data, M.pairs[k].first, Jtmp);
    Jc.middleRows<3>(3 * k) = Jtmp.topRows<3>();
    Jtmp.setZero();
    pin::frame_jacobian_lwa(model, data, M.pairs[k].second, Jtmp);
    Jc.middleRows<3>(3 * k) -= Jtmp.topRows<3>();
  }
}

// SmallSVD: Hestenes' one-sided Jacobi. Plane rotations from the right make every pair of W's
// columns orthogonal to rounding (|w_i . w_j| <= eps |w_i| |w_j|), V accumulating them; s are the
// column norms and U the normalised columns, sorted by s. A column of norm 0 gets a unit vector
// orthogonal to the others in U (its s is 0: the tangent map drops the direction). Made for the
// passive closure Jacobian: finite, O(1) entries, at least as many rows as columns (a wide A
// cannot have all its columns orthogonal and runs every sweep; unscaled squares under- or
// overflow beyond about 1e+-150).
void SmallSVD::compute(const Mat& A) {
  const Index m = A.rows(), p = A.cols(), r = std::min(m, p);
  const double eps = std::numeric_limits<double>::epsilon();
  W = A;
  R.setIdentity(p, p);
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool rotated = false;
    for (Index i = 0; i + 1 < p; ++i)
      for (Index j = i + 1; j < p; ++j) {
        double alpha = 0.0, beta = 0.0, gamma = 0.0;
        for (Index k = 0; k < m; ++k) {
          alpha += W(k, i) * W(k, i);
          beta += W(k, j) * W(k, j);
          gamma += W(k, i) * W(k, j);
        }
        if (!(std::abs(gamma) > eps * std::sqrt(alpha * beta))) continue;  // NaN: no rotation
        rotated = true;
        const double zeta = (beta - alpha) / (2.0 * gamma);
        const double t = (zeta >= 0 ? 1.0 : -1.0) / (std::abs(zeta) + std::sqrt(1.0 + zeta * zeta));
        const double c = 1.0 / std::sqrt(1.0 + t * t), sn = c * t;
        for (Index k = 0; k < m; ++k) {
          const double wi = W(k, i), wj = W(k, j);
          W(k, i) = c * wi - sn * wj;
          W(k, j) = sn * wi + c * wj;
        }
        for (Index k = 0; k < p; ++k) {
          const double vi = R(k, i), vj = R(k, j);
          R(k, i) = c * vi - sn * vj;
          R(k, j) = sn * vi + c * vj;
        }
      }
    if (!rotated) break;
  }
  norms.resize(p);
  for (Index j = 0; j < p; ++j) norms[j] = W.col(j).norm();
  order.resize(p);
  for (Index j = 0; j < p; ++j) {  // insertion sort, stable (std::stable_sort allocates a buffer)
    Index k = j;
    for (; k > 0 && norms[j] > norms[order[k - 1]]; --k) order[k] = order[k - 1];
    order[k] = (int)j;
  }
  s.resize(r);
  U.resize(m, r);
  V.resize(p, r);
  for (Index k = 0; k < r; ++k) {
    const int j = order[k];
    s[k] = norms[j];
    V.col(k) = R.col(j);
    if (s[k] > 0) {
      U.col(k) = W.col(j) / s[k];
      continue;
    }
    // s = 0: the first unit vector e_i that stays longest against U's columns so far
    double best = -1.0;
    for (Index e = 0; e < m; ++e) {
      Vec u = Vec::Unit(m, e);
      for (Index l = 0; l < k; ++l) u -= U.col(l) * U(e, l);
      const double len = u.norm();
      if (len > best) {
        best = len;
        U.col(k) = u / len;
      }
    }
  }
}

// C = op(A) B, or C += op(A) B (op: A^T when transposed), for the closure's small products (the
// tangent map's U^T Jq, V^T S_prev, V k; S v, the predictor x + S dq, U^T c, U^T gamma, V k)
// without the dispatch of a dynamic-size Eigen product, which cost ten times the arithmetic in
// tangent(). Each entry is summed in order from its first product: what Eigen's column-major
// matrix-vector kernel does (below 128 columns), and its row-major one and its coefficient-based
// product up to an inner dimension of 3 (one closure pair); the same bits there, up to the sign
// of an exact zero (Eigen's sums start from +0). More closure pairs round differently, not less
// accurately. B and C are matrices or vectors (one column).
template <bool transposed, bool add = false, class MatB, class MatC>
static void product(const Mat& A, const MatB& B, MatC& C) {
  const Index r = transposed ? A.cols() : A.rows(), k = transposed ? A.rows() : A.cols();
  auto a = [&](Index i, Index l) { return transposed ? A(l, i) : A(i, l); };
  if (!add) C.resize(r, B.cols());
  for (Index j = 0; j < B.cols(); ++j)
    for (Index i = 0; i < r; ++i) {
      double s = k ? a(i, 0) * B(0, j) : 0.0;
      for (Index l = 1; l < k; ++l) s += a(i, l) * B(l, j);
      if (add) C(i, j) += s;
      else C(i, j) = s;
    }
}

// ClosureSet.tangent: S along the right singular vectors of Jp, rows held from S_prev where
// the solved ones are within their rounding noise (or Jp is singular there); the SVD factors
// are left in `out` for the bias and Newton's step
void Robot::tangent(const Mat* S_prev, Asm& out) {
  const Index np = (Index)M.pas.size();
  for (Index j = 0; j < np; ++j) tg_Jp.col(j) = Jc.col(M.pas[j]);
  for (Index j = 0; j < n; ++j) tg_Jq.col(j) = Jc.col(M.ind[j]);
  tg_svd.compute(tg_Jp);
  const Vec& s = tg_svd.s;
  out.U.swap(tg_svd.U);  // the storage changes hands: compute writes all of U and V (finite Jp;
                         // a non-finite one never gets here, its residual stops the solve first)
  out.V.swap(tg_svd.V);
  const double smax = (s.size() && s[0] > 0) ? s[0] : 1.0;
  const double eps = std::numeric_limits<double>::epsilon();
  out.inv.resize(s.size());
  out.noise.resize(s.size());
  const double weakest = std::max(s.size() ? s[s.size() - 1] : smax, M.tol.singular_rtol * smax);
  for (Index i = 0; i < s.size(); ++i) {
    const bool keep = s[i] > M.tol.singular_rtol * smax;
    out.inv[i] = keep ? 1.0 / s[i] : 0.0;
    out.noise[i] = keep ? M.tol.noise_ulps * eps * (smax / weakest) * (smax / s[i])
                        : std::numeric_limits<double>::infinity();
  }
  product<true>(out.U, tg_Jq, tg_k);
  for (Index i = 0; i < s.size(); ++i) tg_k.row(i) *= -out.inv[i];
  if (S_prev) {
    for (Index j = 0; j < np; ++j) tg_Sprev.row(j) = S_prev->row(M.pas[j]);
    product<true>(out.V, tg_Sprev, tg_kprev);
    const double unit = std::max(1.0, tg_k.size() ? tg_k.cwiseAbs().maxCoeff() : 1.0);
    for (Index i = 0; i < s.size(); ++i)
      if (out.inv[i] == 0.0 || (tg_k.row(i) - tg_kprev.row(i)).cwiseAbs().maxCoeff() <= out.noise[i] * unit)
        tg_k.row(i) = tg_kprev.row(i);
  }
  product<false>(out.V, tg_k, tg_Sp);
  out.S.setZero(nv, n);
  for (int j = 0; j < n; ++j) out.S(M.ind[j], j) = 1.0;
  for (Index j = 0; j < np; ++j) out.S.row(M.pas[j]) = tg_Sp.row(j);
}

// Assembly.kappa: condition number of the passive closure Jacobian
double kappa(const Asm& s) {
  if (!s.inv.size()) return 1.0;
  const double last = s.inv[s.inv.size() - 1];
  return last > 0 ? last / s.inv[0] : std::numeric_limits<double>::infinity();
}

// ClosureSet.wrap: passive revolute angles into (-pi, pi]
void Robot::wrap(Vec& x) const {
  constexpr double pi = 3.14159265358979323846;
  for (int j : M.rev) x[j] -= 2.0 * pi * std::ceil((x[j] - pi) / (2.0 * pi));
}

// ClosureSet.solve: Newton on the passive joints from x_guess until the residual is at its
// rounding floor or stops decreasing; the best iterate (S at its x) is left in b
bool Robot::solve(const Vec& q, const Vec& x_guess, const Mat* S_prev) {
  Vec& x = sv_x;
  x = x_guess;
  for (int j = 0; j < n; ++j) x[M.ind[j]] = q[j];
  double best = std::numeric_limits<double>::infinity();
  bool have = false;
  const double eps = std::numeric_limits<double>::epsilon();
  Profile& prof = profile();
  ++prof.solves;
  for (int it = 0; it < M.tol.max_newton; ++it) {
    ++prof.iterations;
    closure_pass(x);
    sv_fk = x;
    residual();
    const double res = c.cwiseAbs().maxCoeff();
    if (!std::isfinite(res) || (have && res >= best)) break;
    jacobian();
    tangent(S_prev, b);
    b.x = x;
    best = res;
    have = true;
    if (res <= M.tol.residual_floor_ulps * eps * size()) break;
    product<true>(b.U, c, sv_step);
    sv_step.array() *= b.inv.array();
    for (size_t j = 0; j < M.pas.size(); ++j) x[M.pas[j]] -= b.V.row(j).dot(sv_step);
  }
  if (!have || !(best < M.tol.assembly_fail_tol)) return false;
  b.q = q;
  wrap(b.x);
  if (b.x == sv_fk) keep_placements(b.x);  // data's placements are at b.x
  return true;
}

// clic.model.closure._walk: predictor-corrector continuation from `from` to q; the result in w
// (each accepted step's solve is swapped into w, which `cur` then points to: no copies)
bool Robot::walk(const Asm& from, const Vec& q) {
  const Asm* cur = &from;  // the last accepted step
  auto stop = [&] {  // w.q is where the walk stopped (the failure's message reads it)
    if (cur != &w) w = *cur;
    return false;
  };
  as_delta = q - from.q;
  const double length = as_delta.cwiseAbs().maxCoeff();
  if (length == 0.0) {
    if (!solve(q, from.x, &from.S)) return stop();
    std::swap(w, b);
    w_kappa = kappa(w);
    return true;
  }
  w_kappa = 1.0;
  double t = 0.0, h = std::min(1.0, M.tol.continuation_step / length);
  bool probed = false;
  const long budget = (long)std::ceil(length / M.tol.continuation_step) + M.tol.max_continuation_solves;
  for (long solves = 0; t < 1.0; ++solves) {
    if (solves == budget) return stop();
    const double t_next = std::min(1.0, t + h);
    if (t_next == 1.0) as_qk = q; else as_qk = from.q + as_delta * t_next;
    as_dq = as_qk - cur->q;
    as_guess = cur->x;
    product<false, true>(cur->S, as_dq, as_guess);
    double corr = std::numeric_limits<double>::infinity();
    if (solve(as_qk, as_guess, &cur->S)) {
      as_corr = b.x - as_guess;
      wrap(as_corr);
      corr = 0.0;
      for (int j : M.pas) corr = std::max(corr, std::abs(as_corr[j]));
    }
    if (!(corr <= 0.5 * as_dq.cwiseAbs().maxCoeff())) {
      h *= 0.5;  // Newton went far from the predictor: likely another branch (or none)
      if (h * length < M.tol.min_continuation_step) return stop();
      if (h * length < M.tol.fold_probe_step && !probed) {
        probed = true;  // creeping towards a fold: is q beyond it?
        if (!solve(q, cur->x, &cur->S)) return stop();
      }
      continue;
    }
    std::swap(w, b);
    cur = &w;
    w_kappa = std::max(w_kappa, kappa(w));
    t = t_next;
    h = std::min(2.0 * h, M.tol.continuation_step / length);
  }
  return true;
}

// clic.model.closure.continuation: from the current assembly, else from the reference one
void Robot::assemble(const Vec& q) {
  const double jump = (q - a.q).cwiseAbs().maxCoeff();
  if (!(jump <= M.tol.max_jump)) {
    std::ostringstream msg;  // made only on failure: a stream costs a locale per construction
    msg.precision(3);
    msg << "the closure cannot be assembled at q=" << vec_str(q) << ": it is " << jump
        << " rad from the last assembled posture (more than " << M.tol.max_jump
        << "); the state has diverged";
    throw AssemblyError(msg.str());
  }
  // a walk that met kappa > kappa_canonical (near a fold) is redone from the reference, unless
  // it started at the reference posture (it is then the reference's walk already)
  const bool from_reference = a.q == ref.q;
  const bool found = walk(a, q);
  if (found && (w_kappa <= M.tol.kappa_canonical || from_reference)) {
    std::swap(a, w);
    return;
  }
  if (found) std::swap(keep, w);
  ++profile().reference_walks;
  if (!from_reference && walk(ref, q)) {
    std::swap(a, w);
    return;
  }
  if (found) {  // the reference's segment leaves the workspace: the walk's branch
    std::swap(a, keep);
    return;
  }
  std::ostringstream msg;
  msg.precision(3);
  msg << "the closure cannot be assembled at q=" << vec_str(q) << " on its assembly branch: the "
      << "continuation stopped at q=" << vec_str(w.q) << " (at, or outside, the edge of the "
      << "mechanism's workspace)";
  throw AssemblyError(msg.str());
}

// Robot._at
void Robot::at(const Vec& q) {
  if (!q.allFinite()) throw NonFiniteError("q holds non-finite values " + vec_str(q));
  if (q == a.q) return;
  if (!M.closed) {
    for (int j = 0; j < n; ++j) a.x[M.ind[j]] = q[j];
    a.q = q;
    return;
  }
  Section s(Profile::ASSEMBLY);
  ++profile().assemblies;
  assemble(q);
}

void Robot::keep_placements(const Vec& x) {
  if (!M.velocity_only) return;  // nothing would read them
  // the key last: a copy that fails leaves a key of NaN, which equals no x (and is not
  // re-allocated, as emptying it would be at every change of key)
  kept_x.fill(std::numeric_limits<double>::quiet_NaN());
  kept_liMi = data.liMi;
  kept_oMi = data.oMi;
  kept_x = x;
}

// Robot._bias: tree acceleration b with Jc (S ddq + b) + dJc v = 0; along v_i a component
// within its rounding noise (noise_i x the closure points' accelerations / sigma_max) is dropped
void Robot::bias(const Vec& v, Vec& bv) {
  bv.setZero(nv);
  if (!M.closed || !v.any()) return;
  if (placements_kept()) {
    ++kept_passes;
    data.oMi = kept_oMi;  // what the frame accelerations read, which other passes may overwrite
    pin::velocity_pass(model, data, M.axis, kept_liMi, v);
  } else {
    pin::forward_kinematics(model, data, a.x, v, zero_v);
    keep_placements(a.x);
  }
  double scale = 0.0;
  for (size_t k = 0; k < M.pairs.size(); ++k) {
    const Eigen::Vector3d ap = pin::frame_classical_acceleration_lwa(model, data, M.pairs[k].first);
    const Eigen::Vector3d ac = pin::frame_classical_acceleration_lwa(model, data, M.pairs[k].second);
    gam.segment<3>(3 * k) = ap - ac;
    scale = std::max({scale, ap.cwiseAbs().maxCoeff(), ac.cwiseAbs().maxCoeff()});
  }
  const double smax = (a.inv.size() && a.inv[0] > 0) ? 1.0 / a.inv[0] : 1.0;
  product<true>(a.U, gam, bias_k);
  for (Index i = 0; i < bias_k.size(); ++i) {
    bias_k[i] *= a.inv[i];
    if (std::abs(bias_k[i]) <= a.noise[i] * (scale / smax)) bias_k[i] = 0.0;
  }
  product<false>(a.V, bias_k, bias_p);
  bias_p = -bias_p;
  for (size_t j = 0; j < M.pas.size(); ++j) bv[M.pas[j]] = bias_p[j];
}

// clic.model.balanced: (u / l, l w) with l a power of two making both the same size, so that a
// polarised bilinear term Gamma(u, w) = 1/4 [h(u + w) - h(u - w)] neither cancels nor overflows
void Robot::balance(const Vec& u, const Vec& w, Vec& ub, Vec& wb) const {
  const double nu = u.cwiseAbs().maxCoeff(), nw = w.cwiseAbs().maxCoeff();
  if (std::max(nu, nw) <= M.tol.polarisation_balance) {
    ub = u;
    wb = w;
    return;
  }
  if (nu == 0.0 || nw == 0.0) {
    ub.setZero(u.size());
    wb.setZero(w.size());
    return;
  }
  const int k = (int)std::lround(0.5 * (std::log2(nu) - std::log2(nw)));
  ub = u.unaryExpr([k](double x) { return std::ldexp(x, -k); });
  wb = w.unaryExpr([k](double x) { return std::ldexp(x, k); });
}

// Pinocchio's joint-torque regressor Y_t(a.x, v, ddx), on the placements kept at a.x when the
// joints allow it (a tree's first call makes them: the Slotine-Li regressor's two calls share them)
const Mat& Robot::joint_regressor(const Vec& v, const Vec& ddx) {
  if (use_kept && M.velocity_only && !placements_kept()) {
    pin::forward_kinematics(model, data, a.x);
    keep_placements(a.x);
  }
  if (!placements_kept()) return pin::joint_torque_regressor(model, data, a.x, v, ddx);
  ++kept_passes;
  return pin::joint_torque_regressor_pass(model, data, M.axis, kept_liMi, v, ddx);
}

// Robot._tree_regressor on the base inertial and armature columns:
// [S^T Y_t(x, S v, S a + b)[:, ii], S_f^T (S a + b)_f for the armature joints f]
void Robot::tree_regressor(const Vec& v, const Vec& ddx, Mat& out) {
  const Mat* Y;
  if (M.identity) {
    Y = &joint_regressor(v, ddx);
  } else {
    product<false>(a.S, v, vt);
    bias(vt, tr_b);
    acc = tr_b;
    product<false, true>(a.S, ddx, acc);
    Y = &joint_regressor(vt, acc);
  }
  const Index ni = M.ii.size();
  out.resize(n, ni + M.ai.size());
  if (M.identity) {
    for (Index j = 0; j < ni; ++j) out.col(j) = Y->col(M.ii[j]);
  } else {
    for (Index j = 0; j < ni; ++j) out.col(j).noalias() = a.S.transpose() * Y->col(M.ii[j]);
  }
  for (size_t k = 0; k < M.ai.size(); ++k) {
    const int f = M.fric[M.ai[k]];
    if (M.identity) {
      out.col(ni + k).setZero();
      out(f, ni + k) = ddx[f];
    } else {
      out.col(ni + k) = a.S.row(f).transpose() * acc[f];
    }
  }
}

// Robot._friction_columns[:, fi]: column j (term t, joint f) is S[f]^T phi_t(S[f] dq), with
// phi = v (viscous), tanh(v / v_c) (Coulomb), 1 (offset)
void Robot::friction_columns(const Vec& dq, Eigen::Ref<Mat> out) {
  const int nf = (int)M.fric.size();
  for (size_t j = 0; j < M.fi.size(); ++j) {
    const int row = M.fric[M.fi[j] % nf], kind = M.kinds[M.fi[j] / nf];
    const double v = a.S.row(row).dot(dq);
    const double phi = kind == 0 ? v : kind == 1 ? std::tanh(v / M.v_c) : 1.0;
    out.col(j) = a.S.row(row).transpose() * phi;
  }
}

// Slotine-Li regressor on the base columns (n x pb). Two regressor calls, gravity included:
// with N(u) = C(u) u quadratic and Y_t(u, a) = M a + N(u) + g,
//   2 Y_t(c dq + s phi2, phi1) - Y_t(sqrt2 (c dq - s phi2), phi1)
//     = M phi1 + 8 c s Gamma(dq, phi2) + g   (the N(dq), N(phi2) terms cancel),
// and c = s = 1/sqrt8 makes 8 c s = 1: the Christoffel term C(q, dq) phi2 exactly.
void Robot::regressor(const Vec& dq, const Vec& phi1, const Vec& phi2, Eigen::Ref<Mat> Y) {
  const Index ni = M.ii.size();
  const double c_ = 1.0 / std::sqrt(8.0), r2 = std::sqrt(2.0);
  balance(dq, phi2, bl_u, bl_w);
  reg_v = c_ * (bl_u + bl_w);
  tree_regressor(reg_v, phi1, tmpA);
  reg_v = r2 * c_ * (bl_u - bl_w);
  tree_regressor(reg_v, phi1, tmpB);
  const Index na = M.ai.size();
  Y.leftCols(ni) = 2.0 * tmpA.leftCols(ni) - tmpB.leftCols(ni);
  if (na) Y.rightCols(na) = 2.0 * tmpA.rightCols(na) - tmpB.rightCols(na);
  friction_columns(dq, Y.middleCols(ni, M.fi.size()));
}

// One kinematic pass at tree velocity v (computeJointJacobiansTimeVariation) gives, on the
// base inertial columns, the tree's momentum regressor P (M v = P pi), the regressor D of
// C^T v (= sum_k dJ_k^T h_k, since M' v = C v + C^T v and d/dt sum_k J_k^T h_k at zero
// acceleration = sum_k dJ_k^T h_k + C v) and the gravity regressor G (dV/dx with
// V = -g0 . (m p + R mc)). h_k = X_k^* I_k v_k = X_k^* A(v_k) pi_k, A = bodyRegressor(0, v_k).
void Robot::kinematic_pass(const Vec& v, Mat& P, Mat& D, Mat& G) {
  if (placements_kept()) {  // the Slotine-Li regressor's, at the same assembly
    ++kept_passes;
    pin::joint_jacobians_time_variation_pass(model, data, M.axis, kept_liMi, kept_oMi, v);
  } else {
    pin::joint_jacobians_time_variation(model, data, a.x, v);
  }
  const int nb = model.njoints - 1;
  full_P.setZero(nv, 10 * nb);
  full_D.setZero(nv, 10 * nb);
  full_G.setZero(nv, 10 * nb);
  const Eigen::Vector3d g0 = model.gravity.linear();
  const pinocchio::Motion zero = pinocchio::Motion::Zero();
  for (int j = 1; j <= nb; ++j) {
    const Eigen::Matrix<double, 6, 10> H =
        data.oMi[j].toDualActionMatrix() * pin::body_regressor(zero, data.v[j]);
    const Eigen::Vector3d p = data.oMi[j].translation();
    const Eigen::Matrix3d R = data.oMi[j].rotation();
    // a world-frame Jacobian column is the same for every body the joint supports
    for (const auto sup : model.supports[j]) {
      if (sup == 0) continue;
      const int i = model.joints[sup].idx_v();
      const Eigen::Matrix<double, 6, 1> Ji = data.J.col(i), dJi = data.dJ.col(i);
      full_P.block<1, 10>(i, 10 * (j - 1)).noalias() = Ji.transpose() * H;
      full_D.block<1, 10>(i, 10 * (j - 1)).noalias() = dJi.transpose() * H;
      const Eigen::Vector3d lin = Ji.head<3>(), ang = Ji.tail<3>();
      full_G(i, 10 * (j - 1)) = -g0.dot(lin + ang.cross(p));
      full_G.block<1, 3>(i, 10 * (j - 1) + 1).noalias() = ang.cross(g0).transpose() * R;
    }
  }
  const Index ni = M.ii.size();
  P.resize(nv, ni); D.resize(nv, ni); G.resize(nv, ni);
  for (Index k = 0; k < ni; ++k) {
    P.col(k) = full_P.col(M.ii[k]);
    D.col(k) = full_D.col(M.ii[k]);
    G.col(k) = full_G.col(M.ii[k]);
  }
}

// Momentum Y_p (M dq) and remaining Y_o (-C^T dq + g + F) regressors, from one pass:
//   M_r dq = S^T P,  g_r = S^T G,  C_r^T dq = S^T D + S'^T P,
// where S' e_i = H(dq, e_i) = 1/4 [b(dq + e_i) - b(dq - e_i)] is the time derivative of the
// tangent map (S = dx/dq is a Hessian-symmetric map, b(dq) = S' dq its quadratic form).
void Robot::momentum_remaining(const Vec& dq, Eigen::Ref<Mat> Yp, Eigen::Ref<Mat> Yo) {
  const Index ni = M.ii.size();
  product<false>(a.S, dq, vt);
  kinematic_pass(vt, pass_P, pass_D, pass_G);
  if (M.closed) tangent_rate();  // from the pass's dJ, before another pass overwrites it
  if (M.identity) {
    Yp.leftCols(ni) = pass_P;
    Yo.leftCols(ni) = pass_G - pass_D;
  } else {
    Yp.leftCols(ni).noalias() = a.S.transpose() * pass_P;
    Yo.leftCols(ni).noalias() = a.S.transpose() * (pass_G - pass_D);
    if (M.closed) Yo.leftCols(ni).noalias() -= Sdot.transpose() * pass_P;
  }
  Yp.middleCols(ni, M.fi.size()).setZero();
  friction_columns(dq, Yo.middleCols(ni, M.fi.size()));
  // armature: tree momentum e_f v_f (no C of its own): M dq gets S_f^T v_f, C^T dq gets S'_f^T v_f
  const Index off = ni + M.fi.size();
  for (size_t k = 0; k < M.ai.size(); ++k) {
    const int f = M.fric[M.ai[k]];
    Yp.col(off + k) = a.S.row(f).transpose() * vt[f];
    if (M.closed) Yo.col(off + k) = -Sdot.row(f).transpose() * vt[f];
    else Yo.col(off + k).setZero();
  }
}

// S' = dS/dt at the kinematic pass's tree velocity v = S dq, from its joint Jacobian time
// variation: J_c S = 0 gives J_p S'_p = -dJ_c(v) S (S' is zero on the independent joints), and
// dJ_c(u) w = dJ_c(w) u for any tree velocities u, w (a closure point's acceleration is the
// second derivative of its position), so column i is the bias's polarised bilinear term
// Gamma(S dq, S e_i) without its 2n bias evaluations. Along v_j a component within its rounding
// noise is dropped as in bias(), with |dJ| |S e_i| of the closure points as column i's scale
// (docs/design.md section 3)
void Robot::tangent_rate() {
  // plain loops: the sizes are a few joints, where Eigen's dynamic-size products cost more in
  // dispatch than in arithmetic
  const Index m3 = 3 * (Index)M.pairs.size(), np = (Index)M.pas.size(), rank = a.U.cols();
  sd_G.setZero(m3, n);
  sd_scale.setZero(n);
  for (size_t k = 0; k < M.pairs.size(); ++k) {
    for (int end = 0; end < 2; ++end) {
      const int frame = end ? M.pairs[k].second : M.pairs[k].first;
      sd_dJ.setZero(6, nv);
      pin::frame_jacobian_time_variation_lwa(model, data, frame, sd_dJ);
      for (Index r = 0; r < 3; ++r)
        for (Index i = 0; i < n; ++i) {
          double g = 0.0, bound = 0.0;  // (dJ S)_ri and (|dJ| |S|)_ri
          for (Index j = 0; j < nv; ++j) {
            g += sd_dJ(r, j) * a.S(j, i);
            bound += std::abs(sd_dJ(r, j)) * std::abs(a.S(j, i));
          }
          if (end) sd_G(3 * (Index)k + r, i) -= g;
          else sd_G(3 * (Index)k + r, i) = g;
          sd_scale[i] = std::max(sd_scale[i], bound);
        }
    }
  }
  const double smax = (a.inv.size() && a.inv[0] > 0) ? 1.0 / a.inv[0] : 1.0;
  sd_K.resize(rank, n);  // diag(inv) U^T G, filtered
  for (Index j = 0; j < rank; ++j)
    for (Index i = 0; i < n; ++i) {
      double kji = 0.0;
      for (Index r = 0; r < m3; ++r) kji += a.U(r, j) * sd_G(r, i);
      kji *= a.inv[j];
      sd_K(j, i) = std::abs(kji) <= a.noise[j] * (sd_scale[i] / smax) ? 0.0 : kji;
    }
  Sdot.setZero(nv, n);  // S'_p = -V K
  for (Index p = 0; p < np; ++p)
    for (Index i = 0; i < n; ++i) {
      double s = 0.0;
      for (Index j = 0; j < rank; ++j) s += a.V(p, j) * sd_K(j, i);
      Sdot(M.pas[p], i) = -s;
    }
}

// M_r (factorised) and h = C dq + g + F at (q, dq): what forward dynamics needs
void Robot::dynamics_terms(const Vec& q, const Vec& dq) {
  at(q);
  // one pass of placements for the bias, RNEA and CRBA (a closed chain's assembly has kept
  // them already, unless its best Newton iterate was not the last one)
  if (use_kept && M.velocity_only && !placements_kept()) {
    pin::forward_kinematics(model, data, a.x);
    keep_placements(a.x);
  }
  // a tree with S = I (M.identity) skips the products with S: they would give the same bits
  if (M.identity) fd_v = dq;
  else product<false>(a.S, dq, fd_v);
  bias(fd_v, fd_b);
  const bool kept = placements_kept();
  kept_passes += kept ? 2 : 0;  // RNEA and CRBA
  fd_tree = kept ? pin::rnea_pass(model, data, M.axis, kept_liMi, fd_v, fd_b)
                 : pin::rnea(model, data, a.x, fd_v, fd_b);
  fd_tree += M.damping.cwiseProduct(fd_v);
  if (M.has_coulomb) fd_tree += M.coulomb.cwiseProduct((fd_v / M.v_c).array().tanh().matrix());
  if (M.has_offset) fd_tree += M.offset;
  if (M.identity) fd_h = fd_tree;
  else fd_h.noalias() = a.S.transpose() * fd_tree;
  if (kept) pin::crba_pass(model, data, M.axis, kept_oMi);
  else pin::crba(model, data, a.x);
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
  if (M.identity) {
    fd_lu.compute(data.M);
    return;
  }
  fd_MS.noalias() = data.M * a.S;
  fd_Mr.noalias() = a.S.transpose() * fd_MS;
  fd_lu.compute(fd_Mr);
}

// M_r ddq = tau - h, with Robot.forward_dynamics's checks: a non-finite right-hand side is an
// overflow of the inputs, a non-finite solution a singular M_r
void Robot::solve_dynamics(const Vec& tau, Vec& ddq) {
  fd_rhs = tau - fd_h;
  if (!fd_rhs.allFinite())
    throw NonFiniteError("forward_dynamics: tau - C dq - g - F is not finite at q=" + vec_str(a.q) +
                         ": the inputs overflow double precision");
  ddq = fd_lu.solve(fd_rhs);
  if (!ddq.allFinite())
    throw SingularInertiaError("the reduced inertia matrix M(q) is singular at q=" + vec_str(a.q) +
                               ": some joint moves no mass or inertia (check the URDF's "
                               "<inertial> elements)");
}

void Robot::forward_dynamics(const Vec& q, const Vec& dq, const Vec& tau, Vec& ddq) {
  dynamics_terms(q, dq);
  solve_dynamics(tau, ddq);
}

// the same for two torques at one state (the logged acceleration and RK4's first stage)
void Robot::forward_dynamics2(const Vec& q, const Vec& dq, const Vec& tau1, const Vec& tau2, Vec& a1,
                              Vec& a2) {
  dynamics_terms(q, dq);
  solve_dynamics(tau1, a1);
  solve_dynamics(tau2, a2);
}

// (3, n) linear part of the world-aligned frame Jacobian, reduced
void Robot::frame_jacobian3(const Vec& q, int fid, Mat& J3) {
  M.check_frame(fid);
  at(q);
  Jtmp.setZero();
  pin::compute_frame_jacobian_lwa(model, data, a.x, fid, Jtmp);
  J3.noalias() = Jtmp.topRows<3>() * a.S;
}

}  // namespace clic
