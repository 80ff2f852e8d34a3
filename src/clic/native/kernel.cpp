// clic's compiled kernel: the robot model, the CLIC tick and the sampled-data loop in C++.
//
// The same mathematics as the Python reference implementation, line for line:
//   Robot      <-> clic.model.Robot and clic.closure.ClosureSet (assembly, tangent map,
//                  acceleration bias, polarised Slotine-Li / momentum / remaining regressors,
//                  forward dynamics)
//   Clic       <-> clic.controllers.clic.CLIC with clic.impedance.ReferenceGenerator,
//                  clic.filters.FirstOrder and clic.excitation.{SlidingWindow, Excitation}
//   simulate   <-> clic.sim.Simulator.run (RK4, torque held, f_e at every stage)
// Every constant (matrix exponentials, filter weights, base columns, ...) is computed in Python
// and handed over; this file only does the per-tick arithmetic. tests/test_native.py checks it
// against the Python implementation to 1e-10.
//
// Plain C interface (ctypes): every matrix is row-major double, every call returns 0 on success
// and a nonzero code with a message in clic_last_error() otherwise.

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/serialization.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace {

using Eigen::Index;
using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MapVec = Eigen::Map<const Vec>;
using MapRow = Eigen::Map<const RowMat>;

thread_local std::string g_error;

// same constants as clic.closure and clic.model
constexpr double SINGULAR_RTOL = 1e-9;
constexpr double TANGENT_FILTER_RTOL = 1e-2;
constexpr double RESIDUAL_TOL = 1e-13;
constexpr double ASSEMBLY_FAIL_TOL = 1e-9;
constexpr double CONTINUATION_STEP = 0.1;
constexpr int MAX_NEWTON = 30;
constexpr double MAX_JUMP = 1e3;  // [rad or m] clic.model.MAX_JUMP

// status codes, mapped to clic errors by clic.native.robot.check
enum Status {
  OK = 0, ASSEMBLY = 1, NONFINITE_TORQUE = 2, DIVERGED = 3, NONFINITE = 4, SINGULAR = 5,
  UNKNOWN_FRAME = 6, INTERNAL = 7
};
// [rad/s] clic.model.POLARISATION_BALANCE
constexpr double POLARISATION_BALANCE = 256.0;

struct Failure {
  int code;
  std::string what;
};

// clic.model.balanced: (u / l, l w) with l a power of two making both the same size, so that a
// polarised bilinear term Gamma(u, w) = 1/4 [h(u + w) - h(u - w)] neither cancels nor overflows
void balance(const Vec& u, const Vec& w, Vec& ub, Vec& wb) {
  const double nu = u.cwiseAbs().maxCoeff(), nw = w.cwiseAbs().maxCoeff();
  if (std::max(nu, nw) <= POLARISATION_BALANCE) {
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

std::string vec_str(const Vec& v) {
  std::ostringstream s;
  s.precision(4);
  s << "[";
  for (Index i = 0; i < v.size(); ++i) s << (i ? " " : "") << v[i];
  s << "]";
  return s.str();
}

// ------------------------------------------------------------------------------------------
// The robot model in independent coordinates (clic.model.Robot)
// ------------------------------------------------------------------------------------------
struct Robot {
  pinocchio::Model model;
  pinocchio::Data data;
  int n = 0, nv = 0;
  std::vector<int> ind, pas;                 // tree velocity indices
  std::vector<std::pair<int, int>> pairs;    // closure point frames (parent, child)
  bool closed = false, identity = false;     // identity: a tree with S = I
  Vec damping;
  std::vector<int> fric;                     // friction joints (tree indices)
  std::vector<int> ii, fi;                   // base columns: inertial, friction
  int pb = 0;

  // assembly (clic.closure.Assembly)
  Vec aq, ax;
  Mat aS, aJpf;

  // workspace
  Mat Jc, Jtmp, tmpA, tmpB, full_P, full_D, full_G, pass_P, pass_D, pass_G;
  Vec c, vt, acc, gam, zero_v, fd_h, fd_v, fd_b, fd_rhs, tr_b, bias_p;
  Mat fd_MS, fd_Mr;
  Eigen::PartialPivLU<Mat> fd_lu;
  // closure solver workspaces (no allocation per tick)
  Mat tg_Jp, tg_Jq, tg_Sp, tg_Sprev, sv_S, sv_Jpf, sv_Jpt, as_S, as_Jpf;
  Vec tg_inv, tg_f, sv_x, sv_step, as_delta, as_start, as_qk, as_guess, as_x;
  Eigen::JacobiSVD<Mat> tg_svd;
  // momentum/remaining workspaces
  Mat Sdot;
  Vec sd_e, sd_bp, sd_bm, bl_u, bl_w;

  Robot(const std::string& txt, int n_, const int* ind_, int npas, const int* pas_, int npairs,
        const int* pairs_, const double* damping_, int nf, const int* fric_, int nii,
        const int* ii_, int nfi, const int* fi_) {
    model.loadFromString(txt);
    data = pinocchio::Data(model);
    n = n_;
    nv = model.nv;
    ind.assign(ind_, ind_ + n);
    pas.assign(pas_, pas_ + npas);
    for (int k = 0; k < npairs; ++k) pairs.emplace_back(pairs_[2 * k], pairs_[2 * k + 1]);
    closed = npairs > 0;
    identity = !closed && n == nv;
    for (int k = 0; identity && k < n; ++k) identity = ind[k] == k;
    damping = MapVec(damping_, nv);
    fric.assign(fric_, fric_ + nf);
    ii.assign(ii_, ii_ + nii);
    fi.assign(fi_, fi_ + nfi);
    pb = nii + nfi;
    Jc.resize(3 * npairs, nv);
    tg_Jp.resize(3 * npairs, npas);
    tg_Jq.resize(3 * npairs, n);
    tg_Sp.resize(npas, n);
    tg_Sprev.resize(npas, n);
    if (npairs) tg_svd = Eigen::JacobiSVD<Mat>(3 * npairs, npas, Eigen::ComputeThinU | Eigen::ComputeThinV);
    Jtmp.resize(6, nv);
    c.resize(3 * npairs);
    gam.resize(3 * npairs);
    zero_v = Vec::Zero(nv);
  }

  // -- closure -----------------------------------------------------------------------------
  void residual() {
    for (size_t k = 0; k < pairs.size(); ++k)
      c.segment<3>(3 * k) = data.oMf[pairs[k].first].translation() -
                            data.oMf[pairs[k].second].translation();
  }

  void jacobian() {
    Jc.setZero();
    for (size_t k = 0; k < pairs.size(); ++k) {
      Jtmp.setZero();
      pinocchio::getFrameJacobian(model, data, pairs[k].first, pinocchio::LOCAL_WORLD_ALIGNED, Jtmp);
      Jc.middleRows<3>(3 * k) = Jtmp.topRows<3>();
      Jtmp.setZero();
      pinocchio::getFrameJacobian(model, data, pairs[k].second, pinocchio::LOCAL_WORLD_ALIGNED, Jtmp);
      Jc.middleRows<3>(3 * k) -= Jtmp.topRows<3>();
    }
  }

  // ClosureSet.tangent: S and the filtered and truncated pseudo-inverses (the rank is not needed here)
  void tangent(const Mat& S_prev, Mat& S, Mat& Jpf, Mat& Jpt) {
    const Index np = (Index)pas.size();
    Mat& Jp = tg_Jp;
    Mat& Jq = tg_Jq;
    for (Index j = 0; j < np; ++j) Jp.col(j) = Jc.col(pas[j]);
    for (Index j = 0; j < n; ++j) Jq.col(j) = Jc.col(ind[j]);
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
      const bool keep = s[i] > SINGULAR_RTOL * smax;
      double s8 = std::pow(s[i] / (TANGENT_FILTER_RTOL * smax), 8);
      f[i] = s8 / (s8 + 1.0);
      inv[i] = keep ? 1.0 / s[i] : 0.0;
    }
    Jpt.noalias() = V * inv.asDiagonal() * U.transpose();
    Jpf.noalias() = V * (f.cwiseProduct(inv)).asDiagonal() * U.transpose();
    S.setZero(nv, n);
    for (int j = 0; j < n; ++j) S(ind[j], j) = 1.0;
    // the kernel always starts from the Python model's assembly, so S_prev always exists
    Mat& Sp = tg_Sp;
    Mat& Sprev_p = tg_Sprev;
    for (Index j = 0; j < np; ++j) Sprev_p.row(j) = S_prev.row(pas[j]);
    Sp.noalias() = -Jpf * Jq;
    Sp += Sprev_p;
    Sp.noalias() -= V * f.asDiagonal() * (V.transpose() * Sprev_p);
    for (Index j = 0; j < np; ++j) S.row(pas[j]) = Sp.row(j);
  }

  // ClosureSet.solve: Newton on the passive joints from x_guess
  void solve(const Vec& q, const Vec& x_guess, const Mat& S_prev, Vec& x_out, Mat& S_out,
             Mat& Jpf_out) {
    Vec& x = sv_x;
    x = x_guess;
    for (int j = 0; j < n; ++j) x[ind[j]] = q[j];
    double res = std::numeric_limits<double>::infinity(), prev_step = res;
    Mat& S = sv_S;
    Mat& Jpf = sv_Jpf;
    Mat& Jpt = sv_Jpt;
    bool have = false;
    for (int it = 0; it < MAX_NEWTON; ++it) {
      pinocchio::forwardKinematics(model, data, x);
      pinocchio::updateFramePlacements(model, data);
      residual();
      res = c.cwiseAbs().maxCoeff();
      pinocchio::computeJointJacobians(model, data, x);
      jacobian();
      tangent(S_prev, S, Jpf, Jpt);
      have = true;
      if (res < RESIDUAL_TOL) {
        Vec& corr = sv_step;
        corr.noalias() = Jpf * c;
        for (size_t j = 0; j < pas.size(); ++j) x[pas[j]] -= corr[j];
        x_out.swap(x); S_out.swap(S); Jpf_out.swap(Jpf);
        return;
      }
      Vec& step = sv_step;
      step.noalias() = Jpt * c;
      for (size_t j = 0; j < pas.size(); ++j) x[pas[j]] -= step[j];
      if (!x.allFinite()) break;
      double size = step.size() ? step.cwiseAbs().maxCoeff() : 0.0;
      if (size < 1e-15 || size > 0.9 * prev_step) break;
      prev_step = size;
    }
    if (have && res < ASSEMBLY_FAIL_TOL) {
      x_out.swap(x); S_out.swap(S); Jpf_out.swap(Jpf);
      return;
    }
    std::ostringstream msg;
    msg.precision(3);
    msg << "the closure cannot be assembled at q=" << vec_str(q) << ": residual " << res
        << " m after Newton; the configuration is outside the mechanism's workspace";
    throw Failure{ASSEMBLY, msg.str()};
  }

  // Robot._assemble: continuation from the current assembly
  void assemble(const Vec& q) {
    Vec& delta = as_delta;
    delta = q - aq;
    const double jump = delta.cwiseAbs().maxCoeff();
    if (!(jump <= MAX_JUMP)) {
      std::ostringstream msg;
      msg.precision(3);
      msg << "the closure cannot be assembled at q=" << vec_str(q) << ": it is " << jump
          << " rad from the last assembled posture (more than " << MAX_JUMP
          << "); the state has diverged";
      throw Failure{ASSEMBLY, msg.str()};
    }
    int steps = std::max(1, (int)std::ceil(jump / CONTINUATION_STEP));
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
  void at(const Vec& q) {
    if (!q.allFinite()) throw Failure{NONFINITE, "q holds non-finite values " + vec_str(q)};
    if (q == aq) return;
    if (!closed) {
      for (int j = 0; j < n; ++j) ax[ind[j]] = q[j];
      aq = q;
      return;
    }
    assemble(q);
  }

  // Robot._bias: tree acceleration b with Jc (S ddq + b) + dJc v = 0
  void bias(const Vec& v, Vec& b) {
    b.setZero(nv);
    if (!closed || !v.any()) return;
    pinocchio::forwardKinematics(model, data, ax, v, zero_v);
    for (size_t k = 0; k < pairs.size(); ++k)
      gam.segment<3>(3 * k) =
          pinocchio::getFrameClassicalAcceleration(model, data, pairs[k].first, pinocchio::LOCAL_WORLD_ALIGNED).linear() -
          pinocchio::getFrameClassicalAcceleration(model, data, pairs[k].second, pinocchio::LOCAL_WORLD_ALIGNED).linear();
    bias_p.noalias() = -aJpf * gam;
    for (size_t j = 0; j < pas.size(); ++j) b[pas[j]] = bias_p[j];
  }

  // Robot._tree_regressor on the base inertial columns: S^T Y_t(x, S v, S a + b)[:, ii]
  void tree_regressor(const Vec& v, const Vec& a, Mat& out) {
    if (identity) {
      pinocchio::computeJointTorqueRegressor(model, data, ax, v, a);
    } else {
      vt.noalias() = aS * v;
      bias(vt, tr_b);
      acc = tr_b;
      acc.noalias() += aS * a;
      pinocchio::computeJointTorqueRegressor(model, data, ax, vt, acc);
    }
    const auto& Y = data.jointTorqueRegressor;
    out.resize(n, ii.size());
    if (identity) {
      for (size_t j = 0; j < ii.size(); ++j) out.col(j) = Y.col(ii[j]);
    } else {
      for (size_t j = 0; j < ii.size(); ++j) out.col(j).noalias() = aS.transpose() * Y.col(ii[j]);
    }
  }

  // Robot._friction_columns[:, fi]: column j is S[f_j]^T (S[f_j] dq)
  void friction_columns(const Vec& dq, Eigen::Ref<Mat> out) {
    for (size_t j = 0; j < fi.size(); ++j) {
      int row = fric[fi[j]];
      double s = aS.row(row).dot(dq);
      out.col(j) = aS.row(row).transpose() * s;
    }
  }

  // Slotine-Li regressor on the base columns (n x pb). Two regressor calls, gravity included:
  // with N(u) = C(u) u quadratic and Y_t(u, a) = M a + N(u) + g,
  //   2 Y_t(c dq + s phi2, phi1) - Y_t(sqrt2 (c dq - s phi2), phi1)
  //     = M phi1 + 8 c s Gamma(dq, phi2) + g   (the N(dq), N(phi2) terms cancel),
  // and c = s = 1/sqrt8 makes 8 c s = 1: the Christoffel term C(q, dq) phi2 exactly.
  void regressor(const Vec& dq, const Vec& phi1, const Vec& phi2, Eigen::Ref<Mat> Y) {
    const Index ni = ii.size();
    const double c = 1.0 / std::sqrt(8.0), r2 = std::sqrt(2.0);
    balance(dq, phi2, bl_u, bl_w);
    tree_regressor(c * (bl_u + bl_w), phi1, tmpA);
    tree_regressor(r2 * c * (bl_u - bl_w), phi1, tmpB);
    Y.leftCols(ni) = 2.0 * tmpA - tmpB;
    friction_columns(dq, Y.rightCols(fi.size()));
  }

  // One kinematic pass at tree velocity v (computeJointJacobiansTimeVariation) gives, on the
  // base inertial columns, the tree's momentum regressor P (M v = P pi), the regressor D of
  // C^T v (= sum_k dJ_k^T h_k, since M' v = C v + C^T v and d/dt sum_k J_k^T h_k at zero
  // acceleration = sum_k dJ_k^T h_k + C v) and the gravity regressor G (dV/dx with
  // V = -g0 . (m p + R mc)). h_k = X_k^* I_k v_k = X_k^* A(v_k) pi_k, A = bodyRegressor(0, v_k).
  void kinematic_pass(const Vec& v, Mat& P, Mat& D, Mat& G) {
    pinocchio::computeJointJacobiansTimeVariation(model, data, ax, v);
    const int nb = model.njoints - 1;
    full_P.setZero(nv, 10 * nb);
    full_D.setZero(nv, 10 * nb);
    full_G.setZero(nv, 10 * nb);
    const Eigen::Vector3d g0 = model.gravity.linear();
    const pinocchio::Motion zero = pinocchio::Motion::Zero();
    for (int j = 1; j <= nb; ++j) {
      const Eigen::Matrix<double, 6, 10> H =
          data.oMi[j].toDualActionMatrix() * pinocchio::bodyRegressor(zero, data.v[j]);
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
    const Index ni = ii.size();
    P.resize(nv, ni); D.resize(nv, ni); G.resize(nv, ni);
    for (Index k = 0; k < ni; ++k) {
      P.col(k) = full_P.col(ii[k]);
      D.col(k) = full_D.col(ii[k]);
      G.col(k) = full_G.col(ii[k]);
    }
  }

  // Momentum Y_p (M dq) and remaining Y_o (-C^T dq + g + F) regressors, from one pass:
  //   M_r dq = S^T P,  g_r = S^T G,  C_r^T dq = S^T D + S'^T P,
  // where S' e_i = H(dq, e_i) = 1/4 [b(dq + e_i) - b(dq - e_i)] is the time derivative of the
  // tangent map (S = dx/dq is a Hessian-symmetric map, b(dq) = S' dq its quadratic form).
  void momentum_remaining(const Vec& dq, Eigen::Ref<Mat> Yp, Eigen::Ref<Mat> Yo) {
    const Index ni = ii.size();
    if (closed) {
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
    if (identity) {
      Yp.leftCols(ni) = pass_P;
      Yo.leftCols(ni) = pass_G - pass_D;
    } else {
      Yp.leftCols(ni).noalias() = aS.transpose() * pass_P;
      Yo.leftCols(ni).noalias() = aS.transpose() * (pass_G - pass_D);
      if (closed) Yo.leftCols(ni).noalias() -= Sdot.transpose() * pass_P;
    }
    Yp.rightCols(fi.size()).setZero();
    friction_columns(dq, Yo.rightCols(fi.size()));
  }

  // M_r (factorised) and h = C dq + g + F at (q, dq): what forward dynamics needs
  void dynamics_terms(const Vec& q, const Vec& dq) {
    at(q);
    fd_v.noalias() = aS * dq;
    bias(fd_v, fd_b);
    fd_h.noalias() = aS.transpose() * (pinocchio::rnea(model, data, ax, fd_v, fd_b) + damping.cwiseProduct(fd_v));
    pinocchio::crba(model, data, ax);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    fd_MS.noalias() = data.M * aS;
    fd_Mr.noalias() = aS.transpose() * fd_MS;
    fd_lu.compute(fd_Mr);
  }

  // M_r ddq = tau - h, with Robot.forward_dynamics's checks: a non-finite right-hand side is an
  // overflow of the inputs, a non-finite solution a singular M_r
  void solve_dynamics(const Vec& tau, Vec& ddq) {
    fd_rhs = tau - fd_h;
    if (!fd_rhs.allFinite())
      throw Failure{NONFINITE, "forward_dynamics: tau - C dq - g - F is not finite at q=" +
                                   vec_str(aq) + ": the inputs overflow double precision"};
    ddq = fd_lu.solve(fd_rhs);
    if (!ddq.allFinite())
      throw Failure{SINGULAR, "the reduced inertia matrix M(q) is singular at q=" + vec_str(aq) +
                                  ": some joint moves no mass or inertia (check the URDF's "
                                  "<inertial> elements)"};
  }

  // reduced forward dynamics: M_r ddq = tau - h
  void forward_dynamics(const Vec& q, const Vec& dq, const Vec& tau, Vec& ddq) {
    dynamics_terms(q, dq);
    solve_dynamics(tau, ddq);
  }

  // the same for two torques at one state (the logged acceleration and RK4's first stage)
  void forward_dynamics2(const Vec& q, const Vec& dq, const Vec& tau1, const Vec& tau2, Vec& a1, Vec& a2) {
    dynamics_terms(q, dq);
    solve_dynamics(tau1, a1);
    solve_dynamics(tau2, a2);
  }

  void check_frame(int fid) const {
    if (fid < 0 || fid >= model.nframes) {
      std::ostringstream s;
      s << "frame id " << fid << " is not in the model (ids 0.." << model.nframes - 1 << ")";
      throw Failure{UNKNOWN_FRAME, s.str()};
    }
  }

  // (3, n) linear part of the world-aligned frame Jacobian, reduced
  void frame_jacobian3(const Vec& q, int fid, Mat& J3) {
    check_frame(fid);
    at(q);
    Jtmp.setZero();
    pinocchio::computeFrameJacobian(model, data, ax, fid, pinocchio::LOCAL_WORLD_ALIGNED, Jtmp);
    J3 = Jtmp.topRows<3>() * aS;
  }
};

// ------------------------------------------------------------------------------------------
// The CLIC controller (clic.controllers.clic.CLIC)
// ------------------------------------------------------------------------------------------
struct Clic {
  Robot* r;
  int n, p, pb;
  Mat T;  // (pb, p)
  bool T_identity;  // the robot's own base parameters: no product with T
  double k1, gamma, kp, eps, alpha, rho, dt;
  Vec k2, md, bd, kd;
  bool encourage, rule_max;
  int stride;
  // reference generator
  Mat Phi, G0, G1;
  Vec state, xi;
  // filters
  double decay, b_zoh, b0, b1;
  Mat lpZ, Zprev;
  Vec lpy, tau_prev, u_prev;
  bool has_u = false;
  // sliding window
  int m;
  std::vector<Mat> Wbuf;
  std::vector<Vec> ybuf;
  long count = 0;
  Mat SQ, Ffirst, Q, F_new;
  Vec SN, Gfirst, N, G_new;
  // excitation
  bool has_Te = false;
  double Te = 0.0, lambda_min = 0.0, lambda_e = 0.0;
  long ticks = 0;
  Mat Qe;
  Vec Ne;
  bool lu_valid = false;
  double lu_key = 0.0;
  Eigen::PartialPivLU<Mat> lu;
  // estimate and telemetry
  Vec theta0, theta, e2, beta, e_p;
  // workspace
  Mat Yb, Ypb, Yob, Y, Yp, Z, W;

  Clic(Robot* robot, int p_, const double* T_, double k1_, const double* k2_, double gamma_,
       double kp_, double eps_, double alpha_, double rho_, int encourage_, int rule_max_,
       int stride_, int m_, double dt_, const double* Phi_, const double* G0_, const double* G1_,
       const double* md_, const double* bd_, const double* kd_, const double* filt,
       const double* theta0_)
      : r(robot), n(robot->n), p(p_), pb(robot->pb) {
    T = MapRow(T_, pb, p);
    T_identity = pb == p && T.isIdentity(0.0);
    k1 = k1_; gamma = gamma_; kp = kp_; eps = eps_; alpha = alpha_; rho = rho_; dt = dt_;
    k2 = MapVec(k2_, n); md = MapVec(md_, n); bd = MapVec(bd_, n); kd = MapVec(kd_, n);
    encourage = encourage_ != 0; rule_max = rule_max_ != 0; stride = stride_; m = m_;
    Phi = MapRow(Phi_, 2 * n, 2 * n);
    G0 = MapRow(G0_, 2 * n, n);
    G1 = MapRow(G1_, 2 * n, n);
    decay = filt[0]; b_zoh = filt[1]; b0 = filt[2]; b1 = filt[3];
    theta0 = MapVec(theta0_, p);
    Wbuf.assign(m + 1, Mat::Zero(n, p));
    ybuf.assign(m + 1, Vec::Zero(n));
    Yb.resize(n, pb); Ypb.resize(n, pb); Yob.resize(n, pb);
    reset_state();
  }

  void reset_state() {
    theta = theta0;
    count = 0; ticks = 0; has_Te = false; Te = 0.0; lambda_min = 0.0; lambda_e = 0.0;
    SQ = Mat::Zero(p, p); Q = SQ; Ffirst = SQ; Qe = SQ; F_new = SQ;
    SN = Vec::Zero(p); N = SN; Gfirst = SN; Ne = SN; G_new = SN;
    for (auto& w : Wbuf) w.setZero();
    for (auto& y : ybuf) y.setZero();
    lu_valid = false;
    has_u = false;
    e2 = Vec::Zero(n); beta = Vec::Zero(n); e_p = Vec::Zero(p);
  }

  Vec xi_of(const Vec& qd, const Vec& dqd, const Vec& ddqd, const Vec& tau_e) const {
    return ddqd + (bd.cwiseProduct(dqd) + kd.cwiseProduct(qd) + tau_e).cwiseQuotient(md);
  }

  // CLIC._regressors_for_W: Y_p T and Z = (Y_o - alpha Y_p) T
  void regressors_for_W(const Vec& dq) {
    r->momentum_remaining(dq, Ypb, Yob);
    if (T_identity) {
      Yp = Ypb;
      Z = Yob - alpha * Ypb;
    } else {
      Yp.noalias() = Ypb * T;
      Z.noalias() = (Yob - alpha * Ypb) * T;
    }
  }

  void reset(double /*t*/, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
             const Vec& dqd, const Vec& ddqd) {
    reset_state();
    state.resize(2 * n);
    state << q, dq;
    xi = xi_of(qd, dqd, ddqd, tau_e);
    r->at(q);
    regressors_for_W(dq);
    lpZ = -alpha * Yp;
    lpy = Vec::Zero(n);
    Zprev = Z;
    tau_prev = tau_e;
  }

  // SlidingWindow.push. Q, SQ, F are symmetric: only their lower triangles are kept (rank-n
  // updates); Q_e is stored whole when it is frozen.
  void window_push(const Mat& Wk, const Vec& yk) {
    const int slots = m + 1;
    const int slot = (int)(count % slots);
    F_new.setZero();
    F_new.selfadjointView<Eigen::Lower>().rankUpdate(Wk.transpose());
    G_new.noalias() = Wk.transpose() * yk;
    if (count > m) {
      SQ.triangularView<Eigen::Lower>() -= Ffirst;
      SN -= Gfirst;
    }
    Wbuf[slot] = Wk;
    ybuf[slot] = yk;
    SQ.triangularView<Eigen::Lower>() += F_new;
    SN += G_new;
    count += 1;
    if (count % slots == 0) {  // once per window: exact sums
      SQ.setZero();
      SN.setZero();
      for (int k = 0; k < slots; ++k) {
        SQ.selfadjointView<Eigen::Lower>().rankUpdate(Wbuf[k].transpose());
        SN.noalias() += Wbuf[k].transpose() * ybuf[k];
      }
    }
    if (count == 1) {
      Ffirst = F_new;
      Gfirst = G_new;
      Q.setZero();
      N.setZero();
      return;
    }
    if (count > m) {
      const int first = (int)(count % slots);
      Ffirst.setZero();
      Ffirst.selfadjointView<Eigen::Lower>().rankUpdate(Wbuf[first].transpose());
      Gfirst.noalias() = Wbuf[first].transpose() * ybuf[first];
    }
    Q.triangularView<Eigen::Lower>() = dt * (SQ - 0.5 * (Ffirst + F_new));
    N = dt * (SN - 0.5 * (Gfirst + G_new));
  }

  // Excitation.push
  void excitation_push(double t, const Mat& Wk, const Vec& yk) {
    window_push(Wk, yk);
    ticks += 1;
    const bool full = count > m;
    const bool searching = !has_Te || rule_max;
    if (!(searching && full) && (ticks % stride)) return;
    Eigen::SelfAdjointEigenSolver<Mat> es(Q, Eigen::EigenvaluesOnly);
    lambda_min = es.eigenvalues()[0];
    if (full && lambda_min >= rho && (!has_Te || (rule_max && lambda_min > lambda_e))) {
      has_Te = true;
      Te = t;
      Qe = Q.selfadjointView<Eigen::Lower>();
      Ne = N;
      lambda_e = lambda_min;
    }
  }

  void step(double t, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
            const Vec& dqd, const Vec& ddqd, Vec& u) {
    if (has_u) {  // ReferenceGenerator.advance
      Vec xi_next = xi_of(qd, dqd, ddqd, tau_e);
      state = Phi * state + G0 * xi + G1 * (xi_next - xi);
      xi = xi_next;
    }
    const Vec q_r = state.head(n), dq_r = state.tail(n);
    const Vec ddq_r = xi - (kd.cwiseProduct(q_r) + bd.cwiseProduct(dq_r)).cwiseQuotient(md);
    const Vec e1 = q_r - q, de1 = dq_r - dq;
    e2 = de1 + k1 * e1;
    r->at(q);
    r->regressor(dq, ddq_r + k1 * de1, dq + e2, Yb);
    if (T_identity) Y = Yb; else Y.noalias() = Yb * T;
    if (encourage) {
      const double s = e2.dot(tau_e);
      beta = s >= 0.0 ? Vec((1.0 - std::tanh(s / eps)) * tau_e) : tau_e;
    } else {
      beta = tau_e;
    }
    u = k2.cwiseProduct(e2) + Y * theta - beta;
    // CLIC._filters
    regressors_for_W(dq);
    if (has_u) {
      lpZ *= decay;
      lpZ += b0 * Zprev + b1 * Z;
      lpy *= decay;
      lpy += b_zoh * u_prev;
      lpy += b0 * tau_prev + b1 * tau_e;
    }
    Zprev = Z;
    tau_prev = tau_e;
    W = alpha * Yp + lpZ;
    excitation_push(t, W, lpy);
    if (has_Te) e_p = Ne - Qe * theta; else e_p.setZero();
    // CLIC._update
    const double stp = dt * gamma;
    const Vec grad = Y.transpose() * e2;
    if (!has_Te || kp == 0.0) {
      theta += stp * grad;
    } else {
      if (!lu_valid || lu_key != Te) {
        lu.compute(Mat::Identity(p, p) + stp * kp * Qe);
        lu_valid = true;
        lu_key = Te;
      }
      theta = lu.solve(theta + stp * (grad + kp * Ne));
    }
    u_prev = u;
    has_u = true;
  }

  // q_r, dq_r, theta_hat, e2, beta, e_p, lambda_min, T_e (NaN before it)
  void telemetry(double* out) const {
    // the log holds the estimate *before* this tick's update, like the Python _log
    Eigen::Map<Vec>(out, n) = state.head(n);
    Eigen::Map<Vec>(out + n, n) = state.tail(n);
    Eigen::Map<Vec>(out + 2 * n, p) = theta_logged;
    Eigen::Map<Vec>(out + 2 * n + p, n) = e2;
    Eigen::Map<Vec>(out + 3 * n + p, n) = beta;
    Eigen::Map<Vec>(out + 4 * n + p, p) = e_p;
    out[4 * n + 2 * p] = lambda_min;
    out[4 * n + 2 * p + 1] = has_Te ? Te : std::numeric_limits<double>::quiet_NaN();
  }
  Vec theta_logged;
};

template <class F>
int guarded(F&& f) {
  try {
    f();
    return OK;
  } catch (const Failure& e) {
    g_error = e.what;
    return e.code;
  } catch (const std::exception& e) {
    g_error = e.what();
    return INTERNAL;
  }
}

}  // namespace

extern "C" {

const char* clic_last_error() { return g_error.c_str(); }

void* clic_robot_new(const char* txt, int n, const int* ind, int npas, const int* pas,
                     int npairs, const int* pairs, const double* damping, int nf,
                     const int* fric, int nii, const int* ii, int nfi, const int* fi) {
  try {
    return new Robot(txt, n, ind, npas, pas, npairs, pairs, damping, nf, fric, nii, ii, nfi, fi);
  } catch (const std::exception& e) {
    g_error = e.what();
    return nullptr;
  }
}

void clic_robot_free(void* h) { delete static_cast<Robot*>(h); }

// seed the assembly (q, x, S, filtered pseudo-inverse) from the Python model
int clic_robot_set_assembly(void* h, const double* q, const double* x, const double* S,
                            int jrows, int jcols, const double* Jpf) {
  auto* r = static_cast<Robot*>(h);
  return guarded([&] {
    r->aq = MapVec(q, r->n);
    r->ax = MapVec(x, r->nv);
    r->aS = MapRow(S, r->nv, r->n);
    r->aJpf = jrows * jcols ? Mat(MapRow(Jpf, jrows, jcols)) : Mat(0, 0);
  });
}

int clic_robot_full_configuration(void* h, const double* q, double* x, double* S) {
  auto* r = static_cast<Robot*>(h);
  return guarded([&] {
    r->at(MapVec(q, r->n));
    Eigen::Map<Vec>(x, r->nv) = r->ax;
    Eigen::Map<RowMat>(S, r->nv, r->n) = r->aS;
  });
}

// Y (Slotine-Li), Y_p, Y_o on the base columns, each (n, pb) row-major; Y_p/Y_o may be null
int clic_robot_regressors(void* h, const double* q, const double* dq, const double* phi1,
                          const double* phi2, double* Y, double* Yp, double* Yo) {
  auto* r = static_cast<Robot*>(h);
  return guarded([&] {
    const Vec vq = MapVec(q, r->n), vdq = MapVec(dq, r->n);
    r->at(vq);
    Mat out(r->n, r->pb);
    if (Y) {
      r->regressor(vdq, MapVec(phi1, r->n), MapVec(phi2, r->n), out);
      Eigen::Map<RowMat>(Y, r->n, r->pb) = out;
    }
    if (Yp || Yo) {
      Mat out2(r->n, r->pb);
      r->momentum_remaining(vdq, out, out2);
      if (Yp) Eigen::Map<RowMat>(Yp, r->n, r->pb) = out;
      if (Yo) Eigen::Map<RowMat>(Yo, r->n, r->pb) = out2;
    }
  });
}

int clic_robot_forward_dynamics(void* h, const double* q, const double* dq, const double* tau,
                                double* ddq) {
  auto* r = static_cast<Robot*>(h);
  return guarded([&] {
    Vec a;
    r->forward_dynamics(MapVec(q, r->n), MapVec(dq, r->n), MapVec(tau, r->n), a);
    Eigen::Map<Vec>(ddq, r->n) = a;
  });
}

int clic_robot_frame_jacobian3(void* h, const double* q, int fid, double* J3) {
  auto* r = static_cast<Robot*>(h);
  return guarded([&] {
    Mat J;
    r->frame_jacobian3(MapVec(q, r->n), fid, J);
    Eigen::Map<RowMat>(J3, 3, r->n) = J;
  });
}

void* clic_ctrl_new(void* robot, int p, const double* T, double k1, const double* k2,
                    double gamma, double kp, double eps, double alpha, double rho, int encourage,
                    int rule_max, int stride, int m, double dt, const double* Phi,
                    const double* G0, const double* G1, const double* md, const double* bd,
                    const double* kd, const double* filt, const double* theta0) {
  try {
    return new Clic(static_cast<Robot*>(robot), p, T, k1, k2, gamma, kp, eps, alpha, rho,
                    encourage, rule_max, stride, m, dt, Phi, G0, G1, md, bd, kd, filt, theta0);
  } catch (const std::exception& e) {
    g_error = e.what();
    return nullptr;
  }
}

void clic_ctrl_free(void* h) { delete static_cast<Clic*>(h); }

// in: t, then q, dq, tau_e, q_d, dq_d, ddq_d packed (6n)
int clic_ctrl_reset(void* h, double t, const double* in) {
  auto* c = static_cast<Clic*>(h);
  const int n = c->n;
  return guarded([&] {
    c->reset(t, MapVec(in, n), MapVec(in + n, n), MapVec(in + 2 * n, n), MapVec(in + 3 * n, n),
             MapVec(in + 4 * n, n), MapVec(in + 5 * n, n));
  });
}

int clic_ctrl_step(void* h, double t, const double* in, double* u, double* telemetry) {
  auto* c = static_cast<Clic*>(h);
  const int n = c->n;
  return guarded([&] {
    Vec uu;
    c->theta_logged = c->theta;
    c->step(t, MapVec(in, n), MapVec(in + n, n), MapVec(in + 2 * n, n), MapVec(in + 3 * n, n),
            MapVec(in + 4 * n, n), MapVec(in + 5 * n, n), uu);
    Eigen::Map<Vec>(u, n) = uu;
    if (telemetry) c->telemetry(telemetry);
  });
}

// the estimate after the last update (p)
void clic_ctrl_theta(void* h, double* theta) {
  auto* c = static_cast<Clic*>(h);
  Eigen::Map<Vec>(theta, c->p) = c->theta;
}

// The sampled-data loop of clic.sim.Simulator.run for a CLIC controller, ticks k0 .. k0 + count
// - 1 of a run of `ticks` ticks (the caller runs it in chunks: progress, Ctrl-C, bounded memory;
// the controller is reset at k0 = 0). Chunk-local arrays, row i for tick k0 + i:
//   desired: (count, 3n) q_d, dq_d, ddq_d
//   f_tick:  (count, 3) f_e at every tick; f_stage: (count, substeps, 3, 3) f_e at the RK4
//            stage times t + j h + {0, h/2, h}, exactly as the Python loop evaluates them;
//            both null: no force
//   limit:   (n) torque limit or null
//   out:     (count, 3n) q, dq, ddq; u_out, tau_out: (count, n); telem: (count, 4n + 2p + 2)
//   q_io, dq_io: the state at tick k0 in, at tick k0 + count out; u_prev_io: the torque held
//            before tick k0 in (ignored at k0 = 0), the last one out.
// done[0]: the rows written; done[1]: the tick being computed when a nonzero status stopped the
// loop (the tick whose row was written last if the failure came in its RK4 period).
int clic_simulate(void* plant_h, void* ctrl_h, int k0, int count, int ticks, double dt, int substeps,
                  double* q_io, double* dq_io, double* u_prev_io, const double* desired,
                  const double* f_tick, const double* f_stage, int fid, const double* limit, double* out,
                  double* u_out, double* tau_out, double* telem, int* done) {
  auto* P = static_cast<Robot*>(plant_h);
  auto* C = static_cast<Clic*>(ctrl_h);
  const int n = P->n, tw = 4 * n + 2 * C->p + 2;
  const double h = dt / substeps;
  done[0] = 0;
  done[1] = k0;
  return guarded([&] {
    if (f_tick) P->check_frame(fid);
    Vec q = MapVec(q_io, n), dq = MapVec(dq_io, n), u, u_prev = MapVec(u_prev_io, n), ddq, a1,
        tau_e(n), tau_s(n);
    Vec in(6 * n), q2, v2, q3, v3, q4, v4, k1a, k2a, k3a, k4a;
    Mat J3;
    // tau_e = J(q)^T f at the force frame (zero without a force)
    auto tau_at = [&](const Vec& qq, const double* f, Vec& out_tau) {
      if (!f_tick) {
        out_tau.setZero(n);
        return;
      }
      P->frame_jacobian3(qq, fid, J3);
      out_tau.noalias() = J3.transpose() * Eigen::Map<const Eigen::Vector3d>(f);
    };
    for (int i = 0; i < count; ++i) {
      const int k = k0 + i;
      const double t = k * dt;
      done[1] = k;
      tau_at(q, f_tick ? f_tick + 3L * i : nullptr, tau_e);
      in << q, dq, tau_e, MapVec(desired + 3L * n * i, 3 * n);
      if (k == 0) C->reset(t, q, dq, tau_e, in.segment(3 * n, n), in.segment(4 * n, n), in.segment(5 * n, n));
      C->theta_logged = C->theta;
      C->step(t, q, dq, tau_e, in.segment(3 * n, n), in.segment(4 * n, n), in.segment(5 * n, n), u);
      if (!u.allFinite()) {
        std::ostringstream s;
        s << "non-finite torque " << vec_str(u) << " at t=" << t << " s";
        throw Failure{NONFINITE_TORQUE, s.str()};
      }
      if (limit) u = u.cwiseMax(-MapVec(limit, n)).cwiseMin(MapVec(limit, n));
      // the logged acceleration (previous torque still held) and RK4's first stage share M, h
      P->forward_dynamics2(q, dq, (k == 0 ? u : u_prev) + tau_e, u + tau_e, ddq, a1);
      u_prev = u;
      Eigen::Map<Vec>(out + 3L * n * i, n) = q;
      Eigen::Map<Vec>(out + 3L * n * i + n, n) = dq;
      Eigen::Map<Vec>(out + 3L * n * i + 2 * n, n) = ddq;
      Eigen::Map<Vec>(u_out + (long)n * i, n) = u;
      Eigen::Map<Vec>(tau_out + (long)n * i, n) = tau_e;
      C->telemetry(telem + (long)tw * i);
      done[0] = i + 1;
      if (k == ticks - 1) break;
      for (int j = 0; j < substeps; ++j) {  // Simulator._rk4
        const double* fs = f_stage ? f_stage + 9L * (substeps * (long)i + j) : nullptr;
        if (j == 0) {
          k1a = a1;
        } else {
          tau_at(q, fs, tau_s);
          P->forward_dynamics(q, dq, u + tau_s, k1a);
        }
        q2 = q + 0.5 * h * dq;
        v2 = dq + 0.5 * h * k1a;
        tau_at(q2, fs ? fs + 3 : nullptr, tau_s);
        P->forward_dynamics(q2, v2, u + tau_s, k2a);
        q3 = q + 0.5 * h * v2;
        v3 = dq + 0.5 * h * k2a;
        tau_at(q3, fs ? fs + 3 : nullptr, tau_s);
        P->forward_dynamics(q3, v3, u + tau_s, k3a);
        q4 = q + h * v3;
        v4 = dq + h * k3a;
        tau_at(q4, fs ? fs + 6 : nullptr, tau_s);
        P->forward_dynamics(q4, v4, u + tau_s, k4a);
        q += h / 6 * (dq + 2 * v2 + 2 * v3 + v4);
        dq += h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a);
      }
      if (!(q.allFinite() && dq.allFinite())) {
        std::ostringstream s;
        s << "the state diverged at t=" << t << " s (q=" << vec_str(q) << ")";
        throw Failure{DIVERGED, s.str()};
      }
    }
    Eigen::Map<Vec>(q_io, n) = q;
    Eigen::Map<Vec>(dq_io, n) = dq;
    Eigen::Map<Vec>(u_prev_io, n) = u_prev;
  });
}

}  // extern "C"
