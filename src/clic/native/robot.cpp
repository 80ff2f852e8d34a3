// The robot model in independent coordinates: clic.model.RobotModel (Model) and clic.model.Robot
// with clic.closure.ClosureSet (Robot: one state).
#include <cmath>
#include <limits>
#include <sstream>

#include "kernel.hpp"

namespace clic {

std::string vec_str(const Vec& v) {
  std::ostringstream s;
  s.precision(4);
  s << "[";
  for (Index i = 0; i < v.size(); ++i) s << (i ? " " : "") << v[i];
  s << "]";
  return s.str();
}

Model::Model(const std::string& text, int n_, std::vector<int> ind_, std::vector<int> pas_,
             std::vector<std::pair<int, int>> pairs_, const Vec& damping_, std::vector<int> fric_,
             std::vector<int> ii_, std::vector<int> fi_, const Tolerances& tol_, const Vec& q0_,
             const Vec& x0_, const Mat& S0_, const Mat& Jpf0_)
    : model(pin::model_from_string(text)), n(n_), nv(model.nv), ind(std::move(ind_)),
      pas(std::move(pas_)), pairs(std::move(pairs_)), damping(damping_), fric(std::move(fric_)),
      ii(std::move(ii_)), fi(std::move(fi_)), tol(tol_), q0(q0_), x0(x0_), S0(S0_), Jpf0(Jpf0_) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("kernel model: " + what); };
  if ((int)ind.size() != n || damping.size() != nv || x0.size() != nv || q0.size() != n ||
      S0.rows() != nv || S0.cols() != n)
    bad("sizes do not match the Pinocchio model");
  for (int j : ind) if (j < 0 || j >= nv) bad("an independent index is out of range");
  for (int j : pas) if (j < 0 || j >= nv) bad("a passive index is out of range");
  for (int j : fric) if (j < 0 || j >= nv) bad("a friction index is out of range");
  for (auto [a, b] : pairs)
    if (a < 0 || a >= model.nframes || b < 0 || b >= model.nframes) bad("a closure frame is out of range");
  for (int j : fi) if (j < 0 || j >= (int)fric.size()) bad("a friction column is out of range");
  for (int j : ii) if (j < 0 || j >= 10 * (model.njoints - 1)) bad("an inertial column is out of range");
  closed = !pairs.empty();
  identity = !closed && n == nv;
  for (int k = 0; identity && k < n; ++k) identity = ind[k] == k;
  pb = (int)(ii.size() + fi.size());
}

void Model::check_frame(int fid) const {
  if (fid < 0 || fid >= model.nframes) {
    std::ostringstream s;
    s << "frame id " << fid << " is not in the model (ids 0.." << model.nframes - 1 << ")";
    throw FrameNotFoundError(s.str());
  }
}

Robot::Robot(std::shared_ptr<const Model> model_)
    : mp(std::move(model_)), M(*mp), model(M.model), data(M.model), n(M.n), nv(M.nv),
      aq(M.q0), ax(M.x0), aS(M.S0), aJpf(M.Jpf0) {
  const Index m3 = 3 * (Index)M.pairs.size(), np = (Index)M.pas.size();
  Jc.resize(m3, nv);
  tg_Jp.resize(m3, np);
  tg_Jq.resize(m3, n);
  tg_Sp.resize(np, n);
  tg_Sprev.resize(np, n);
  if (m3) tg_svd = Eigen::JacobiSVD<Mat>(m3, np, Eigen::ComputeThinU | Eigen::ComputeThinV);
  Jtmp = Matrix6x::Zero(6, nv);
  c.resize(m3);
  gam.resize(m3);
  zero_v = Vec::Zero(nv);
}

// -- closure (ClosureSet) ----------------------------------------------------------------------
void Robot::residual() {
  for (size_t k = 0; k < M.pairs.size(); ++k)
    c.segment<3>(3 * k) = data.oMf[M.pairs[k].first].translation() -
                          data.oMf[M.pairs[k].second].translation();
}

void Robot::jacobian() {
  Jc.setZero();
  for (size_t k = 0; k < M.pairs.size(); ++k) {
    Jtmp.setZero();
    pin::frame_jacobian_lwa(model, data, M.pairs[k].first, Jtmp);
    Jc.middleRows<3>(3 * k) = Jtmp.topRows<3>();
    Jtmp.setZero();
    pin::frame_jacobian_lwa(model, data, M.pairs[k].second, Jtmp);
    Jc.middleRows<3>(3 * k) -= Jtmp.topRows<3>();
  }
}

// ClosureSet.tangent: S and the filtered and truncated pseudo-inverses
void Robot::tangent(const Mat& S_prev, Mat& S, Mat& Jpf, Mat& Jpt) {
  const Index np = (Index)M.pas.size();
  Mat& Jp = tg_Jp;
  Mat& Jq = tg_Jq;
  for (Index j = 0; j < np; ++j) Jp.col(j) = Jc.col(M.pas[j]);
  for (Index j = 0; j < n; ++j) Jq.col(j) = Jc.col(M.ind[j]);
  tg_svd.compute(Jp, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec& s = tg_svd.singularValues();
  const Mat& U = tg_svd.matrixU();
  const Mat& V = tg_svd.matrixV();
  double smax = (s.size() && s[0] > 0) ? s[0] : 1.0;
  Vec& inv = tg_inv;
  Vec& f = tg_f;
  inv.resize(s.size());
  f.resize(s.size());
  for (Index i = 0; i < s.size(); ++i) {
    const bool keep = s[i] > M.tol.singular_rtol * smax;
    double s8 = std::pow(s[i] / (M.tol.tangent_filter_rtol * smax), 8);
    f[i] = s8 / (s8 + 1.0);
    inv[i] = keep ? 1.0 / s[i] : 0.0;
  }
  Jpt.noalias() = V * inv.asDiagonal() * U.transpose();
  Jpf.noalias() = V * (f.cwiseProduct(inv)).asDiagonal() * U.transpose();
  S.setZero(nv, n);
  for (int j = 0; j < n; ++j) S(M.ind[j], j) = 1.0;
  // every state starts from the Python model's reference assembly, so S_prev always exists
  Mat& Sp = tg_Sp;
  Mat& Sprev_p = tg_Sprev;
  for (Index j = 0; j < np; ++j) Sprev_p.row(j) = S_prev.row(M.pas[j]);
  Sp.noalias() = -Jpf * Jq;
  Sp += Sprev_p;
  Sp.noalias() -= V * f.asDiagonal() * (V.transpose() * Sprev_p);
  for (Index j = 0; j < np; ++j) S.row(M.pas[j]) = Sp.row(j);
}

// ClosureSet.solve: Newton on the passive joints from x_guess
void Robot::solve(const Vec& q, const Vec& x_guess, const Mat& S_prev, Vec& x_out, Mat& S_out,
                  Mat& Jpf_out) {
  Vec& x = sv_x;
  x = x_guess;
  for (int j = 0; j < n; ++j) x[M.ind[j]] = q[j];
  double res = std::numeric_limits<double>::infinity(), prev_step = res;
  Mat& S = sv_S;
  Mat& Jpf = sv_Jpf;
  Mat& Jpt = sv_Jpt;
  bool have = false;
  for (int it = 0; it < M.tol.max_newton; ++it) {
    pin::forward_kinematics(model, data, x);
    pin::update_frame_placements(model, data);
    residual();
    res = c.cwiseAbs().maxCoeff();
    pin::joint_jacobians(model, data, x);
    jacobian();
    tangent(S_prev, S, Jpf, Jpt);
    have = true;
    if (res < M.tol.residual_tol) {
      Vec& corr = sv_step;
      corr.noalias() = Jpf * c;
      for (size_t j = 0; j < M.pas.size(); ++j) x[M.pas[j]] -= corr[j];
      x_out.swap(x); S_out.swap(S); Jpf_out.swap(Jpf);
      return;
    }
    Vec& step = sv_step;
    step.noalias() = Jpt * c;
    for (size_t j = 0; j < M.pas.size(); ++j) x[M.pas[j]] -= step[j];
    if (!x.allFinite()) break;
    double size = step.size() ? step.cwiseAbs().maxCoeff() : 0.0;
    if (size < 1e-15 || size > 0.9 * prev_step) break;
    prev_step = size;
  }
  if (have && res < M.tol.assembly_fail_tol) {
    x_out.swap(x); S_out.swap(S); Jpf_out.swap(Jpf);
    return;
  }
  std::ostringstream msg;
  msg.precision(3);
  msg << "the closure cannot be assembled at q=" << vec_str(q) << ": residual " << res
      << " m after Newton; the configuration is outside the mechanism's workspace";
  throw AssemblyError(msg.str());
}

// Robot._assemble: continuation from the current assembly
void Robot::assemble(const Vec& q) {
  Vec& delta = as_delta;
  delta = q - aq;
  const double jump = delta.cwiseAbs().maxCoeff();
  if (!(jump <= M.tol.max_jump)) {
    std::ostringstream msg;
    msg.precision(3);
    msg << "the closure cannot be assembled at q=" << vec_str(q) << ": it is " << jump
        << " rad from the last assembled posture (more than " << M.tol.max_jump
        << "); the state has diverged";
    throw AssemblyError(msg.str());
  }
  int steps = std::max(1, (int)std::ceil(jump / M.tol.continuation_step));
  as_start = aq;
  for (int k = 1; k <= steps; ++k) {
    if (k == steps) as_qk = q; else as_qk = as_start + delta * (double(k) / steps);
    as_guess = ax;
    as_guess.noalias() += aS * (as_qk - aq);
    solve(as_qk, as_guess, aS, as_x, as_S, as_Jpf);
    aq = as_qk; ax.swap(as_x); aS.swap(as_S); aJpf.swap(as_Jpf);
  }
}

// Robot._at
void Robot::at(const Vec& q) {
  if (!q.allFinite()) throw NonFiniteError("q holds non-finite values " + vec_str(q));
  if (q == aq) return;
  if (!M.closed) {
    for (int j = 0; j < n; ++j) ax[M.ind[j]] = q[j];
    aq = q;
    return;
  }
  assemble(q);
}

// Robot._bias: tree acceleration b with Jc (S ddq + b) + dJc v = 0
void Robot::bias(const Vec& v, Vec& b) {
  b.setZero(nv);
  if (!M.closed || !v.any()) return;
  pin::forward_kinematics(model, data, ax, v, zero_v);
  for (size_t k = 0; k < M.pairs.size(); ++k)
    gam.segment<3>(3 * k) = pin::frame_classical_acceleration_lwa(model, data, M.pairs[k].first) -
                            pin::frame_classical_acceleration_lwa(model, data, M.pairs[k].second);
  bias_p.noalias() = -aJpf * gam;
  for (size_t j = 0; j < M.pas.size(); ++j) b[M.pas[j]] = bias_p[j];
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

// Robot._tree_regressor on the base inertial columns: S^T Y_t(x, S v, S a + b)[:, ii]
void Robot::tree_regressor(const Vec& v, const Vec& a, Mat& out) {
  const Mat* Y;
  if (M.identity) {
    Y = &pin::joint_torque_regressor(model, data, ax, v, a);
  } else {
    vt.noalias() = aS * v;
    bias(vt, tr_b);
    acc = tr_b;
    acc.noalias() += aS * a;
    Y = &pin::joint_torque_regressor(model, data, ax, vt, acc);
  }
  out.resize(n, M.ii.size());
  if (M.identity) {
    for (size_t j = 0; j < M.ii.size(); ++j) out.col(j) = Y->col(M.ii[j]);
  } else {
    for (size_t j = 0; j < M.ii.size(); ++j) out.col(j).noalias() = aS.transpose() * Y->col(M.ii[j]);
  }
}

// Robot._friction_columns[:, fi]: column j is S[f_j]^T (S[f_j] dq)
void Robot::friction_columns(const Vec& dq, Eigen::Ref<Mat> out) {
  for (size_t j = 0; j < M.fi.size(); ++j) {
    int row = M.fric[M.fi[j]];
    double s = aS.row(row).dot(dq);
    out.col(j) = aS.row(row).transpose() * s;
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
  tree_regressor(c_ * (bl_u + bl_w), phi1, tmpA);
  tree_regressor(r2 * c_ * (bl_u - bl_w), phi1, tmpB);
  Y.leftCols(ni) = 2.0 * tmpA - tmpB;
  friction_columns(dq, Y.rightCols(M.fi.size()));
}

// One kinematic pass at tree velocity v (computeJointJacobiansTimeVariation) gives, on the
// base inertial columns, the tree's momentum regressor P (M v = P pi), the regressor D of
// C^T v (= sum_k dJ_k^T h_k, since M' v = C v + C^T v and d/dt sum_k J_k^T h_k at zero
// acceleration = sum_k dJ_k^T h_k + C v) and the gravity regressor G (dV/dx with
// V = -g0 . (m p + R mc)). h_k = X_k^* I_k v_k = X_k^* A(v_k) pi_k, A = bodyRegressor(0, v_k).
void Robot::kinematic_pass(const Vec& v, Mat& P, Mat& D, Mat& G) {
  pin::joint_jacobians_time_variation(model, data, ax, v);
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
  if (M.closed) {
    Sdot.resize(nv, n);
    sd_e.setZero(n);
    for (int i = 0; i < n; ++i) {
      sd_e[i] = 1.0;
      balance(dq, sd_e, bl_u, bl_w);
      vt.noalias() = aS * (bl_u + bl_w);
      bias(vt, sd_bp);
      vt.noalias() = aS * (bl_u - bl_w);
      bias(vt, sd_bm);
      sd_e[i] = 0.0;
      Sdot.col(i) = 0.25 * (sd_bp - sd_bm);
    }
  }
  vt.noalias() = aS * dq;
  kinematic_pass(vt, pass_P, pass_D, pass_G);
  if (M.identity) {
    Yp.leftCols(ni) = pass_P;
    Yo.leftCols(ni) = pass_G - pass_D;
  } else {
    Yp.leftCols(ni).noalias() = aS.transpose() * pass_P;
    Yo.leftCols(ni).noalias() = aS.transpose() * (pass_G - pass_D);
    if (M.closed) Yo.leftCols(ni).noalias() -= Sdot.transpose() * pass_P;
  }
  Yp.rightCols(M.fi.size()).setZero();
  friction_columns(dq, Yo.rightCols(M.fi.size()));
}

// M_r (factorised) and h = C dq + g + F at (q, dq): what forward dynamics needs
void Robot::dynamics_terms(const Vec& q, const Vec& dq) {
  at(q);
  fd_v.noalias() = aS * dq;
  bias(fd_v, fd_b);
  fd_h.noalias() = aS.transpose() * (pin::rnea(model, data, ax, fd_v, fd_b) + M.damping.cwiseProduct(fd_v));
  pin::crba(model, data, ax);
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
  fd_MS.noalias() = data.M * aS;
  fd_Mr.noalias() = aS.transpose() * fd_MS;
  fd_lu.compute(fd_Mr);
}

// M_r ddq = tau - h, with Robot.forward_dynamics's checks: a non-finite right-hand side is an
// overflow of the inputs, a non-finite solution a singular M_r
void Robot::solve_dynamics(const Vec& tau, Vec& ddq) {
  fd_rhs = tau - fd_h;
  if (!fd_rhs.allFinite())
    throw NonFiniteError("forward_dynamics: tau - C dq - g - F is not finite at q=" + vec_str(aq) +
                         ": the inputs overflow double precision");
  ddq = fd_lu.solve(fd_rhs);
  if (!ddq.allFinite())
    throw SingularInertiaError("the reduced inertia matrix M(q) is singular at q=" + vec_str(aq) +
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
  pin::compute_frame_jacobian_lwa(model, data, ax, fid, Jtmp);
  J3 = Jtmp.topRows<3>() * aS;
}

}  // namespace clic
