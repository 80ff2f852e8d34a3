// The Cartesian reference: clic.control.cartesian.CartesianReference, line for line (J# by
// the identity it is equal to, not by the SVD: damped_inverse below). The
// deviation z = x_r - x_d is propagated exactly (Phi, G0, G1 from Python); q_r solves
// x(q_r) = x_r by Gauss-Newton with the singularity-robust inverse, dq_r and ddq_r follow
// through J# with the null-space posture term.
#include <pinocchio/spatial/explog.hpp>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "kernel.hpp"

namespace clic {

using V3 = Eigen::Vector3d;
using M3 = Eigen::Matrix3d;

CartesianRef::CartesianRef(Robot* robot, CartesianConstants constants)
    : r(robot), k(std::move(constants)), n(robot->n), m((int)k.rows.size()) {
  lin = 0;
  for (size_t i = 0; i < k.rows.size(); ++i) {
    const int row = k.rows[i];
    if (row < 0 || row > 5 || (i && row <= k.rows[i - 1]))
      throw std::invalid_argument("kernel Cartesian reference: task rows must rise within 0..5");
    if (row < 3) ++lin;
  }
  rot = m - lin == 3;
  if (m < 1 || (m - lin != 0 && !rot) || k.Phi.rows() != 2 * m || k.Phi.cols() != 2 * m ||
      k.G0.rows() != 2 * m || k.G0.cols() != m || k.G1.rows() != 2 * m || k.G1.cols() != m ||
      k.Mi.rows() != m || k.Mi.cols() != m || k.kd.rows() != m || k.bd.rows() != m ||
      k.kd.cols() != m || k.bd.cols() != m || m > n ||
      (k.home.size() != 0 && k.home.size() != n) || k.ik_iterations < 0)
    throw std::invalid_argument("kernel Cartesian reference: constants of the wrong size");
  r->M.check_frame(k.fid);
  z = Vec::Zero(2 * m); xi = Vec::Zero(m);
  q_r = Vec::Zero(n); dq_r = Vec::Zero(n); ddq_r = Vec::Zero(n);
  J6.setZero(6, r->nv);
}

// the full (6, n) world-aligned frame Jacobian through S
void CartesianRef::jacobian6(const Vec& q, Mat& J) {
  r->at(q);
  J6.setZero();
  pin::compute_frame_jacobian_lwa(r->model, r->data, r->a.x, k.fid, J6);
  J.noalias() = J6 * r->a.S;
}

void CartesianRef::rows_of(const Mat& J, Mat& Jr) const {
  Jr.resize(m, J.cols());
  for (int i = 0; i < m; ++i) Jr.row(i) = J.row(k.rows[i]);
}

// Robot.frame_bias: J' dq, the classical acceleration at ddq = 0 (passive joints' bias included)
Vector6 CartesianRef::bias(const Vec& q, const Vec& dq) {
  r->at(q);
  bias_v_.noalias() = r->a.S * dq;
  r->bias(bias_v_, bias_b_);
  pin::forward_kinematics(r->model, r->data, r->a.x, bias_v_, bias_b_);
  return pin::frame_classical_acceleration6_lwa(r->model, r->data, k.fid);
}

// damped_inverse: J# = V diag(s / (s^2 + lambda^2)) U^T = J^T (J J^T + lambda^2 I)^-1 (m <= n,
// the constructor's condition), without the SVD (8 us for a 6 x 7 J, the reference's largest
// cost). s_min >= band, where lambda = 0, is a Cholesky of J J^T - band^2 I, and J# is then
// Q R^-T from J^T = Q R (the error of cond(J), not of cond(J)^2); inside the band s_min comes
// from J J^T's eigenvalues and J J^T + lambda^2 I (condition (s_max^2 + lambda^2) / (s_min^2 +
// lambda^2) <= 1 + s_max^2 / band^2, that of the lambda = 0 side at the band's edge) is
// factorised. A J for which none of this is finite falls back to the SVD. The decompositions
// and products are the workspace's (A_, llt_, qr_, Qm_, X_), each the same call as on a temporary.
double CartesianRef::damping(const Mat& A) {
  B_ = A;
  B_.diagonal().array() -= k.band * k.band;
  if (llt_.compute(B_).info() == Eigen::Success) return 0.0;
  Eigen::SelfAdjointEigenSolver<Mat> es(A, Eigen::EigenvaluesOnly);
  const double s_min = A.rows() ? std::sqrt(std::max(es.eigenvalues()[0], 0.0)) : 0.0;
  return s_min >= k.band ? 0.0
      : k.max_damping * k.max_damping * (1.0 - (s_min / k.band) * (s_min / k.band));
}

double CartesianRef::damped_inverse(const Mat& J, Mat& Jp) {
  const Eigen::Index rows = J.rows();
  A_.noalias() = J * J.transpose();
  const double lam2 = damping(A_);
  bool ok = true;
  if (lam2 == 0.0) {
    qr_.compute(J.transpose());
    // Q's first columns: householderQ() * Identity(n, rows), which applies the reflectors to the
    // identity, telling them it is one when it is square
    Qm_.setIdentity(J.cols(), rows);
    qr_.householderQ().applyThisOnTheLeft(Qm_, work_, Qm_.rows() == Qm_.cols());
    X_ = Qm_.transpose();
    qr_.matrixQR().topRows(rows).triangularView<Eigen::Upper>().solveInPlace(X_);
    Jp = X_.transpose();
  } else {
    A_.diagonal().array() += lam2;
    llt_.compute(A_);
    ok = llt_.info() == Eigen::Success;
    if (ok) Jp = llt_.solve(J).transpose();
  }
  if (ok && Jp.allFinite()) return lam2;
  Eigen::JacobiSVD<Mat> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec w = svd.singularValues().array() / (svd.singularValues().array().square() + lam2);
  Jp.noalias() = svd.matrixV() * w.asDiagonal() * svd.matrixU().transpose();
  return lam2;
}

// deviation(): the frame's motion (p, R, v, a) as the deviation (z, z', z'') from the desired
// (pd, Rd, vd, ad): positions subtract; z_w = log(R Rd^T), z_w' = Jl^-1 (w - Exp(z_w) w_d),
// z_w'' = Jl^-1 (alpha - Exp(z_w) alpha_d - (Jl z_w') x Exp(z_w) w_d)
void CartesianRef::deviation(const V3& p, const M3& R, const Vec& v, const Vec& a, const V3& pd,
                             const M3& Rd, const Vec& vd, const Vec& ad, Vec& z, Vec& dz,
                             Vec& ddz) const {
  z.resize(m); dz.resize(m); ddz.resize(m);
  for (int i = 0; i < lin; ++i) z[i] = p[k.rows[i]] - pd[k.rows[i]];
  dz.head(lin) = v.head(lin) - vd.head(lin);
  ddz.head(lin) = a.head(lin) - ad.head(lin);
  if (!rot) return;
  const V3 zw = pinocchio::log3(M3(R * Rd.transpose()));
  const M3 E = pinocchio::exp3(zw);
  M3 Jr;
  pinocchio::Jexp3(zw, Jr);
  const auto Jl = Jr.transpose().partialPivLu();
  const V3 w_d = E * vd.segment<3>(lin);
  const V3 dzw = Jl.solve(V3(v.segment<3>(lin) - w_d));
  z.segment<3>(lin) = zw;
  dz.segment<3>(lin) = dzw;
  ddz.segment<3>(lin) = Jl.solve(V3(a.segment<3>(lin) - E * ad.segment<3>(lin) -
                                    V3(Jr.transpose() * dzw).cross(w_d)));
}

// the frame's pose and full (6, n) world-aligned Jacobian through S from one kinematic pass
void CartesianRef::kinematics(const Vec& q, V3& p, M3& R, Mat& J) {
  r->at(q);
  pin::joint_jacobians(r->model, r->data, r->a.x);  // forward kinematics included
  pin::update_frame_placement(r->model, r->data, k.fid);
  p = r->data.oMf[k.fid].translation();
  R = r->data.oMf[k.fid].rotation();
  J6.setZero();
  pin::frame_jacobian_lwa(r->model, r->data, k.fid, J6);
  J.noalias() = J6 * r->a.S;
}

// _Kinematics.task: position, rotation, and the task rows of velocity and acceleration
void CartesianRef::task(const Vec& q, const Vec& dq, const Vec& ddq, V3& p, M3& R, Vec& v, Vec& acc) {
  kinematics(q, p, R, Jfull);
  const Vector6 vb = Jfull * dq, ab = Jfull * ddq + bias(q, dq);
  v.resize(m); acc.resize(m);
  for (int i = 0; i < m; ++i) { v[i] = vb[k.rows[i]]; acc[i] = ab[k.rows[i]]; }
}

// _Kinematics.difference: (p, R) - x(q) with x(q) = (pq, Rq): positions, then log(R Rq^T)
void CartesianRef::difference(const V3& p, const M3& R, const V3& pq, const M3& Rq, Vec& e) const {
  e.resize(m);
  for (int i = 0; i < lin; ++i) e[i] = p[k.rows[i]] - pq[k.rows[i]];
  if (rot) e.tail<3>() = pinocchio::log3(M3(R * Rq.transpose()));
}

Vec CartesianRef::force(const Vec& q, const Vec& tau_e) {
  jacobian6(q, Jfull);
  return force_at(tau_e);
}

// f_e = (J J^T + lambda^2 I)^-1 J tau_e with the J of Jfull (left in J)
Vec CartesianRef::force_at(const Vec& tau_e) {
  rows_of(Jfull, J);
  A_.noalias() = J * J.transpose();
  A_.diagonal().array() += damping(A_);
  lu_.compute(A_);
  jtau_.noalias() = J * tau_e;
  return lu_.solve(jtau_);
}

void CartesianRef::update(const Vec& qd, const Vec& dqd, const Vec& ddqd, const Vec& tau_e,
                          const Vec& q, const Vec& dq, bool first) {
  const Vec f = force(q, tau_e);
  xi_next_.noalias() = k.Mi * f;
  V3 pd; M3 Rd;
  task(qd, dqd, ddqd, pd, Rd, vd_, ad_);
  if (first) {
    q_pred_ = q; dq_pred_ = dq;
    V3 p0; M3 R0; Vec v0, a0, z0, dz0, ddz0;
    task(q, dq, Vec::Zero(n), p0, R0, v0, a0);
    deviation(p0, R0, v0, a0, pd, Rd, vd_, ad_, z0, dz0, ddz0);
    z << z0, dz0;
  } else {
    const double dt = k.dt;
    q_pred_ = q_r + dt * dq_r + 0.5 * dt * dt * ddq_r;
    dq_pred_ = dq_r + dt * ddq_r;
    z = k.Phi * z + k.G0 * xi + k.G1 * (xi_next_ - xi);
  }
  xi = xi_next_;
  zz_ = z.head(m);
  dz_ = z.tail(m);
  const Vec ddz = xi - k.Mi * (k.kd * zz_ + k.bd * dz_);
  // _reference_task: x_r = x_d + z
  V3 p = pd; M3 R = Rd;
  v_ = vd_ + dz_;
  a_ = ad_ + ddz;
  for (int i = 0; i < lin; ++i) p[k.rows[i]] += zz_[i];
  if (rot) {
    const V3 zw = zz_.segment<3>(lin), dzw = dz_.segment<3>(lin), ddzw = ddz.segment<3>(lin);
    const M3 E = pinocchio::exp3(zw);
    M3 Jr;
    pinocchio::Jexp3(zw, Jr);
    const M3 Jl = Jr.transpose();  // d/dt Exp(z) = [Jl z']x Exp(z)
    const V3 w_z = Jl * dzw, w_d = E * vd_.segment<3>(lin), al_d = E * ad_.segment<3>(lin);
    v_.segment<3>(lin) = w_z + w_d;
    a_.segment<3>(lin) = Jl * ddzw + w_z.cross(w_d) + al_d;
    R = E * Rd;
  }
  // _solve: Gauss-Newton from the prediction; each iterate's pose and Jacobian from one pass
  Vec& qr = q_it_;
  qr = q_pred_;
  bool at_qr = false;  // Jfull holds J(qr)
  if (!first) {
    V3 pq; M3 Rq;
    for (int it = 0; it < k.ik_iterations; ++it) {
      kinematics(qr, pq, Rq, Jfull);
      at_qr = true;
      difference(p, R, pq, Rq, e_);
      if (e_.cwiseAbs().maxCoeff() < k.ik_tol) break;
      rows_of(Jfull, J);
      damped_inverse(J, Jp);
      qr += Jp * e_;
      at_qr = false;
    }
  }
  if (!at_qr) jacobian6(qr, Jfull);
  rows_of(Jfull, J);
  damped_inverse(J, Jp);
  const Mat N = Mat::Identity(n, n) - Jp * J;
  const Vec dqr = Jp * v_ + N * dq_pred_;
  const Vector6 b6 = bias(qr, dqr);
  b_.resize(m);
  for (int i = 0; i < m; ++i) b_[i] = b6[k.rows[i]];
  // _posture
  Vec a_null;
  if (k.home.size() == 0) a_null = ddqd + k.dn * (dqd - dqr) + k.kn * (qd - qr);
  else a_null = -k.dn * dqr + k.kn * (k.home - qr);
  q_r = qr;
  dq_r = dqr;
  ddq_r = Jp * (a_ - b_) + N * a_null;
}

TaskError::TaskError(Robot* robot, CartesianConstants constants, Mat md_)
    : ref(robot, std::move(constants)), md(std::move(md_)) {
  if (md.rows() != ref.m || md.cols() != ref.m)
    throw std::invalid_argument("kernel task error: Md of the wrong size");
}

// TaskError.error: e_x = f_e - (Md z'' + Bd z' + Kd z) with (z, z', z'') = deviation(now, desired)
Vec TaskError::operator()(const Vec& q, const Vec& dq, const Vec& ddq, const Vec& qd,
                          const Vec& dqd, const Vec& ddqd, const Vec& tau_e) {
  V3 p, pd; M3 R, Rd;
  ref.task(q, dq, ddq, p, R, v_, a_);  // in Python's order: a closed chain assembles q, then q_d
  const Vec f = ref.force_at(tau_e);  // leaves J(q)'s task rows in ref.J (task() does not touch it)
  ref.task(qd, dqd, ddqd, pd, Rd, vd_, ad_);
  ref.deviation(p, R, v_, a_, pd, Rd, vd_, ad_, z_, dz_, ddz_);
  return ref.J.transpose() * (f - (md * ddz_ + ref.k.bd * dz_ + ref.k.kd * z_));
}

}  // namespace clic
