// clic's compiled kernel: the robot model, the CLIC tick and the sampled-data loop in C++.
//
// The same mathematics as the Python reference implementation, line for line:
//   Model      <-> clic.model.description.RobotModel (the immutable description: Pinocchio model, index
//                  sets, closure point frames, base columns, tolerances, reference assembly)
//   Robot      <-> clic.model.state.Robot (one user's state: Pinocchio data and the assembly; the
//                  tangent map, acceleration bias, polarised Slotine-Li / momentum / remaining
//                  regressors and forward dynamics computed with it)
//   Clic       <-> clic.control.clic.CLIC with clic.control.impedance.ReferenceGenerator,
//                  clic.control.filters.FirstOrder and clic.control.excitation.{SlidingWindow, Excitation}
//   simulate   <-> clic.sim.simulator.Simulator.run (RK4, torque held, f_e at every stage), by chunks
// Every constant (tolerances, matrix exponentials, filter weights, base columns, ...) is
// computed in Python and handed over; this code only does the per-tick arithmetic.
// tests/test_native.py checks it against the Python implementation to 1e-10.
//
// Files: kernel.hpp (this), pin_*.cpp (the Pinocchio algorithms apart from the rest, so that no
// compiler process needs more than ~2 GB; pin_frames.cpp and pin_regressor.cpp call theirs by
// declaration only, see there; pin_kinematics.cpp also runs the velocity, RNEA and CRBA
// recursions on kept placements), robot.cpp, controller.cpp, smallest_eigenvalue.cpp, loop.cpp,
// bindings.cpp (the nanobind module clic.native._kernel, which turns the exceptions below into
// clic's Python errors).
#pragma once

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace clic {

using Eigen::Index;
using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Matrix6x = pinocchio::Data::Matrix6x;
using Vector6 = Eigen::Matrix<double, 6, 1>;

// -- errors: each becomes the clic.errors class of the same name in bindings.cpp ------------
struct AssemblyError : std::runtime_error { using std::runtime_error::runtime_error; };
struct NonFiniteError : std::runtime_error { using std::runtime_error::runtime_error; };
struct SingularInertiaError : std::runtime_error { using std::runtime_error::runtime_error; };
struct FrameNotFoundError : std::runtime_error { using std::runtime_error::runtime_error; };
struct SimulationError : std::runtime_error { using std::runtime_error::runtime_error; };

std::string vec_str(const Vec& v);

// -- where the loop's time goes (clic-bench's budget): exclusive nanoseconds per part on this
// thread, while enabled (clic.native._kernel.profile_start / profile_stop). A Section charges
// the time until it ends to its part and pauses the enclosing one, so the parts add up to the
// time inside the kernel. Off, a section costs one branch.
struct Profile {
  enum Part { ASSEMBLY, REGRESSOR, FILTERED, WINDOW, UPDATE, CONTROLLER, WORLD, PLANT, LOOP, COUNT };
  static const char* const NAMES[COUNT];
  bool on = false;
  int current = -1;  // the part being charged, -1 outside every section
  std::chrono::steady_clock::time_point since;
  double ns[COUNT] = {};
  long ticks = 0;
  // what the assemblies cost: closure assemblies, walks from the reference posture (near a
  // fold), Newton solves, Newton iterations; what the window's T_e test costs: tests,
  // tests a certificate decided without a factorisation, eigen-decompositions (every stride)
  long assemblies = 0, reference_walks = 0, solves = 0, iterations = 0;
  long te_tests = 0, te_certified = 0, eigensolves = 0;
  void charge(std::chrono::steady_clock::time_point now) {
    if (current >= 0) ns[current] += std::chrono::duration<double, std::nano>(now - since).count();
    since = now;
  }
};
Profile& profile();
class Section {
 public:
  explicit Section(int part) : p_(profile()), outer_(p_.current) {
    if (!p_.on) return;
    p_.charge(std::chrono::steady_clock::now());
    p_.current = part;
  }
  ~Section() {
    if (!p_.on) return;
    p_.charge(std::chrono::steady_clock::now());
    p_.current = outer_;
  }
  Section(const Section&) = delete;
  Section& operator=(const Section&) = delete;

 private:
  Profile& p_;
  int outer_;
};

// -- the Pinocchio algorithms used, compiled apart (pin_*.cpp) --------------------------------
namespace pin {
void forward_kinematics(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q);
void forward_kinematics(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q, const Vec& v,
                        const Vec& a);
void update_frame_placements(const pinocchio::Model& m, pinocchio::Data& d);
void update_frame_placement(const pinocchio::Model& m, pinocchio::Data& d, int frame);
void joint_jacobians(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q);
// the component of a motion [linear; angular] that is joint j's motion subspace S when S is
// one constant axis of the joint's frame and its bias c is zero (JointModelRX..RZ, PX..PZ),
// else -1: what velocity_pass handles
int axis_component(const pinocchio::Model& m, int joint);
// the velocity and acceleration part of forward_kinematics(q, v, 0) on the placements d.liMi
// already computed at q, for joints with axis_component >= 0 (axis[j] for joint j): d.v, d.a
// equal to those of the whole pass, without its placements (sines, cosines, SE3 products)
void velocity_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
                   const decltype(pinocchio::Data::liMi)& liMi, const Vec& v);
// rnea(q, v, a) on the same terms: Pinocchio's RNEA without its placements, d.tau bitwise
const Vec& rnea_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
                     const decltype(pinocchio::Data::liMi)& liMi, const Vec& v, const Vec& a);
// crba(q) (world convention) on the same terms, from the kept world placements oMi: the upper
// triangle of d.M, Pinocchio's without its placements and centroidal map
void crba_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
               const decltype(pinocchio::Data::oMi)& oMi);
void joint_jacobians_time_variation(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                    const Vec& v);
// joint_jacobians_time_variation(q, v) on kept placements (liMi, oMi at q): d.v, d.ov, d.J, d.dJ
// bitwise Pinocchio's, and d.liMi, d.oMi set to the kept ones
void joint_jacobians_time_variation_pass(const pinocchio::Model& m, pinocchio::Data& d,
                                         const std::vector<int>& axis,
                                         const decltype(pinocchio::Data::liMi)& liMi,
                                         const decltype(pinocchio::Data::oMi)& oMi, const Vec& v);
// world-aligned frame Jacobian time variation from joint_jacobians_time_variation's d.dJ
void frame_jacobian_time_variation_lwa(const pinocchio::Model& m, pinocchio::Data& d, int frame,
                                       Matrix6x& dJ);
// world-aligned frame Jacobian from the joint Jacobians already computed
void frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, int frame, Matrix6x& J);
// the linear rows of frame_jacobian_lwa at data.oMf[frame] (updated before), written into the
// columns that support the frame (subtract: subtracted from them); a model without mimic joints
void frame_point_jacobian(const pinocchio::Model& m, const pinocchio::Data& d, int frame, bool subtract,
                          Eigen::Ref<Mat> J3);
// world-aligned frame Jacobian computed from q (computeFrameJacobian)
void compute_frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                int frame, Matrix6x& J);
Eigen::Vector3d frame_classical_acceleration_lwa(const pinocchio::Model& m, pinocchio::Data& d,
                                                 int frame);
// [linear; angular] classical acceleration of a frame, world-aligned
Vector6 frame_classical_acceleration6_lwa(const pinocchio::Model& m, pinocchio::Data& d,
                                          int frame);
void crba(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q);
const Vec& rnea(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q, const Vec& v,
                const Vec& a);
const Mat& joint_torque_regressor(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                  const Vec& v, const Vec& a);
// joint_torque_regressor(q, v, a) on the same terms: Pinocchio's without its placements, bitwise
const Mat& joint_torque_regressor_pass(const pinocchio::Model& m, pinocchio::Data& d,
                                       const std::vector<int>& axis,
                                       const decltype(pinocchio::Data::liMi)& liMi, const Vec& v,
                                       const Vec& a);
Eigen::Matrix<double, 6, 10> body_regressor(const pinocchio::Motion& v, const pinocchio::Motion& a);
pinocchio::Model model_from_string(const std::string& text);
}  // namespace pin

// the sliding window's Gram matrices (controller.cpp): F's lower triangle = W^T W (Add: +=),
// entry (i, j) summed over W's rows in order from +0; Wt is scratch; F must be p x p
template <bool Add>
void gram_lower(const Mat& W, Mat& Wt, Mat& F);

// lambda_min of a symmetric matrix from its lower triangle, eigvalsh(Q)[0] to rounding, without
// the other eigenvalues (smallest_eigenvalue.cpp); NaN for a non-finite or empty Q. Keeps its
// workspace: one per user.
struct SmallestEigenvalue {
  double operator()(const Mat& Q);

 private:
  Eigen::Tridiagonalization<Mat> tri;
  Mat scaled;
  Vec d, e2;
};

// -- the desired motion (clic.control.trajectory), evaluated in the kernel so that a tick with a
// compiled motion makes no call back into Python (motion.cpp): the families the scenarios are
// built of, composed as in Python. q, dq, ddq as the Python family's __call__ gives them.
struct Motion {
  enum Kind { SINES, PAPER, PHASED, SUM };
  Kind kind = SINES;
  int n = 0;
  // SINES (SumOfSines): arg = w t + phase, q = center + sum_k a0 sin(arg), dq = sum_k a1 cos(arg),
  // ddq = sum_k a2 sin(arg), with a0 = amplitude, a1 = amplitude w, a2 = -amplitude w^2 (n, K)
  Vec center;
  Mat a0, a1, a2, w, phase;
  // PHASED (first until t_switch, then second, blended by the quintic smoothstep over blend
  // seconds) and SUM (first + second): the two parts
  std::vector<Motion> parts;
  double t_switch = 0.0, blend = 1.0;  // blend may be +inf: first for ever, as in Python

  static Motion sines(Vec center, Mat a0, Mat a1, Mat a2, Mat w, Mat phase);
  static Motion paper();  // PaperTrajectory, Eq. (37) of the paper
  static Motion phased(Motion first, Motion second, double t_switch, double blend);
  static Motion sum(Motion first, Motion second);
  // the desired motion at t into q, dq, ddq (resized to n); NonFiniteError for a non-finite t.
  // Not for concurrent use: a composite keeps its parts' values in a scratch of its own (the
  // bindings call it with the interpreter's lock held)
  void at(double t, Vec& q, Vec& dq, Vec& ddq) const;

 private:
  mutable Vec scratch;  // PHASED, SUM: the parts' q, dq, ddq (sized at construction)
  void eval(double t, double* q, double* dq, double* ddq) const;
};

// -- the numerical settings of clic.model.closure and clic.model.state, handed over at
// construction: bound with named fields, each the Python constant of the same name in capitals
struct Tolerances {
  double singular_rtol, noise_ulps, residual_floor_ulps, assembly_fail_tol;
  double continuation_step, min_continuation_step, fold_probe_step, kappa_canonical, max_jump;
  double polarisation_balance;
  int max_newton, max_continuation_solves;
};

// -- a solved configuration of the tree (clic.model.closure.Assembly) ------------------------------
// The thin SVD A = U diag(s) V^T of a small m x p matrix (r = min(m, p) columns, s descending)
// by one-sided Jacobi (robot.cpp): the closure's passive Jacobian, 3 x 2 on the five-bar. Eigen's
// JacobiSVD with its QR preconditioner was a sixth of a five-bar tick's instructions and a quarter
// of its instruction-cache misses (docs/speed.md). Keeps its workspace.
struct SmallSVD {
  Mat U, V;
  Vec s;
  void compute(const Mat& A);

 private:
  Mat W, R;
  Vec norms;
  std::vector<int> order;
};

struct Asm {
  Vec q, x;          // independent coordinates, tree configuration
  Mat S;             // tangent map
  Mat U, V;          // thin SVD of the passive closure Jacobian, Jp = U diag(1/inv) V^T
  Vec inv, noise;    // 1/sigma (0 where singular), rounding-noise unit per direction
};
double kappa(const Asm& s);

// -- the immutable description (clic.model.description.RobotModel) ------------------------------------
struct Model {
  pinocchio::Model model;
  int n = 0, nv = 0, pb = 0;
  std::vector<int> ind, pas;                // tree velocity indices
  std::vector<int> rev;                     // passive revolute joints (tree indices)
  std::vector<std::pair<int, int>> pairs;   // closure point frames (parent, child)
  bool closed = false, identity = false;    // identity: a tree with S = I
  Vec damping, coulomb, offset;             // friction per tree velocity (clic.model.joint_terms)
  double v_c = 0.01;                        // [rad/s] of the Coulomb term's tanh(v / v_c)
  bool has_coulomb = false, has_offset = false;
  std::vector<int> axis;                    // pin::axis_component of each joint (0: universe)
  bool velocity_only = false;               // every joint has one: Robot keeps placements
  std::vector<int> fric;                    // friction joints (tree indices)
  std::vector<int> kinds;                   // friction terms (codes of FRICTION_TERMS), column order
  std::vector<int> ii, fi, ai;              // base columns: inertial, friction block, armature block
  Tolerances tol;
  // the reference assembly every new state starts from
  Vec q0, x0;
  Mat S0;

  Model(const std::string& text, int n, std::vector<int> ind, std::vector<int> pas,
        std::vector<int> rev, std::vector<std::pair<int, int>> pairs, const Vec& damping,
        const Vec& coulomb, const Vec& offset, double v_c, std::vector<int> fric,
        std::vector<int> kinds, std::vector<int> ii, std::vector<int> fi, std::vector<int> ai,
        const Tolerances& tol, const Vec& q0, const Vec& x0, const Mat& S0);
  void check_frame(int fid) const;
};

// -- one user's state and the per-tick model quantities (clic.model.state.Robot) ------------------
struct Robot {
  std::shared_ptr<const Model> mp;
  const Model& M;
  const pinocchio::Model& model;
  pinocchio::Data data;
  const int n, nv;

  // the current assembly; the walk's last accepted step; the best Newton iterate
  Asm a, w, b;
  Asm ref;           // the reference assembly (the walk's second start)
  Asm keep;          // a walk's result while the walk from the reference is tried
  double w_kappa = 1.0;  // the largest condition number of Jp the last walk met

  // workspace
  Mat Jc, tmpA, tmpB, full_P, full_D, full_G, pass_P, pass_D, pass_G;
  Matrix6x Jtmp;
  Vec c, vt, acc, gam, zero_v, fd_h, fd_v, fd_b, fd_rhs, fd_tree, tr_b, bias_p, bias_k;
  Mat fd_MS, fd_Mr;
  Eigen::PartialPivLU<Mat> fd_lu;
  Mat tg_Jp, tg_Jq, tg_Sp, tg_Sprev, tg_k, tg_kprev;
  Vec sv_x, sv_fk, sv_step, as_delta, as_qk, as_dq, as_guess, as_corr;
  SmallSVD tg_svd;
  Mat Sdot, sd_G, sd_K;  // S' (tangent_rate) and its workspace
  Matrix6x sd_dJ;
  Vec sd_scale, bl_u, bl_w, reg_v;
  // placements kept with the tree configuration they are at (the assembly's last Newton pass,
  // bias()'s whole pass, or dynamics_terms' and joint_regressor's own; only when
  // M.velocity_only): the bias, RNEA, CRBA and joint-torque regressor at that configuration need
  // only their recursions (pin::velocity_pass, rnea_pass, crba_pass, joint_torque_regressor_pass)
  Vec kept_x;
  decltype(pinocchio::Data::oMi) kept_oMi, kept_liMi;
  void keep_placements(const Vec& x);
  bool use_kept = true;  // false: Pinocchio's whole passes only (the bindings' check of the above)
  long kept_passes = 0;  // the recursions run on kept placements (bias, RNEA, CRBA, Y_t), for tests
  bool placements_kept() const {
    return use_kept && M.velocity_only && kept_x.size() == a.x.size() && kept_x == a.x;
  }

  explicit Robot(std::shared_ptr<const Model> model);

  void closure_pass(const Vec& x);  // the placements and Jacobians the three below read
  void residual();
  void jacobian(bool pinocchio_call = false);  // Jc at data's placements (true: getFrameJacobian)
  double size() const;
  void tangent(const Mat* S_prev, Asm& out);
  void wrap(Vec& x) const;
  bool solve(const Vec& q, const Vec& x_guess, const Mat* S_prev);
  bool walk(const Asm& from, const Vec& q);
  void assemble(const Vec& q);
  void at(const Vec& q);
  void bias(const Vec& v, Vec& b);
  void balance(const Vec& u, const Vec& w, Vec& ub, Vec& wb) const;
  const Mat& joint_regressor(const Vec& v, const Vec& ddx);
  void tree_regressor(const Vec& v, const Vec& ddx, Mat& out);
  void friction_columns(const Vec& dq, Eigen::Ref<Mat> out);
  void regressor(const Vec& dq, const Vec& phi1, const Vec& phi2, Eigen::Ref<Mat> Y);
  void kinematic_pass(const Vec& v, Mat& P, Mat& D, Mat& G);
  void tangent_rate();
  void momentum_remaining(const Vec& dq, Eigen::Ref<Mat> Yp, Eigen::Ref<Mat> Yo);
  void dynamics_terms(const Vec& q, const Vec& dq);
  void solve_dynamics(const Vec& tau, Vec& ddq);
  void forward_dynamics(const Vec& q, const Vec& dq, const Vec& tau, Vec& ddq);
  void forward_dynamics2(const Vec& q, const Vec& dq, const Vec& tau1, const Vec& tau2, Vec& a1,
                         Vec& a2);
  void frame_jacobian3(const Vec& q, int fid, Mat& J3);
};

// -- layouts: every row that crosses the boundary is declared once here, as a list of named
// parts, and exported to Python as clic.native._kernel.<NAME> [(name, size)], which slices and
// packs the rows by name (clic.native.layout). size: 'n' joints, 'p' parameters, '3' a
// 3-vector, '1' a number. id: the part's enumerator in its layout's enum below.
struct Field {
  const char* name;
  char size;
  int id;
};
using Layout = std::vector<Field>;
int part_size(char size, int n, int p);
int width(const Layout& layout, int n, int p = 0);
// the offset of each part in a row, indexed by id (offsets(layout, n, p)[id])
std::vector<int> offsets(const Layout& layout, int n, int p = 0);

// the record a CLIC tick logs (controller.cpp), in this order in every telemetry row
enum TelemetryId { Q_R, DQ_R, THETA_HAT, E2, BETA, E_P, LAMBDA_MIN, T_E, REARMS };
extern const Layout TELEMETRY;
// the plant's state the loop logs at every tick, and the desired motion it reads per tick
enum OutId { OUT_Q, OUT_DQ, OUT_DDQ };
extern const Layout OUT;
enum DesiredId { Q_D, DQ_D, DDQ_D };
extern const Layout DESIRED;
// the environment's time part c(t) at one RK4 step's stage times t, t + h/2, t + h (per
// substep of a tick; f_tick holds c at the tick itself, one 3-vector)
enum StageId { STAGE_START, STAGE_MIDDLE, STAGE_END };
extern const Layout STAGE;
// what the loop logs of the world at every tick (loop.cpp): what the controller got, the command,
// the measured and true force, the frame's position and velocity
enum WorldOutId { Q_MEAS, DQ_MEAS, U_CMD, F_E_MEAS, F_E, P_FRAME, V_FRAME };
extern const Layout WORLD_OUT;
// one tick's standard normal draws of the sensors (clic.world.sensors.NOISE, which the Python
// reference needs without the kernel: compared with this one before a compiled run)
enum NoiseId { NOISE_Q, NOISE_DQ, NOISE_F };
extern const Layout NOISE;
// one wall (clic.world.environments.Wall): law is the index of its name in WALL_LAWS (which
// clic.world.environments.WALL_LAWS names too, for the Python reference: read from here when a
// wall crosses into the kernel)
enum WallId { WALL_POINT, WALL_NORMAL, WALL_K, WALL_D, WALL_EXPONENT, WALL_MU, WALL_V_SLIP, WALL_LAW };
extern const Layout WALL;
extern const std::vector<const char*> WALL_LAWS;

// -- the CLIC controller (clic.control.clic.CLIC) ------------------------------------------
// everything the Python side computes once; bound with named fields and built by keyword
// (bindings.cpp: every field given, no other), so no two numbers can change places
struct ClicConstants {
  Mat T;                           // (pb, p) parametrisation
  double k1, gamma, k_p, eps, alpha, rho, dt;  // CLICGains, the period
  double rate;                     // [1/s] CLICGains.rate, 0 for None
  double relearn;                  // CLICGains.relearn, 0 for None
  Vec k2, md, bd, kd, theta0;
  bool encourage, rule_max;
  bool learn_applied;              // CLICGains.learn_from == "applied"
  // CLIC.interaction: beta decided on filtered e2, tau_e (decay beta_a = exp(-omega dt)) outside
  // a dead zone of beta_kappa noise deviations (variance averaged with weight noise_w)
  bool beta_filtered, beta_deadzone;
  double beta_a, beta_kappa, noise_w;
  int stride, window;              // lambda_min stride, window length in periods
  Mat Phi, G0, G1;                 // reference generator (8)
  double decay, b_zoh, b0, b1;     // first-order filter (15): clic.control.filters.FilterWeights
};

// -- the Cartesian reference (clic.control.cartesian.CartesianReference), computed once in Python
struct CartesianConstants {  // bound with named fields and built by keyword, as ClicConstants
  std::vector<int> rows;     // the task rows of a world-aligned frame Jacobian (AXES order)
  int fid = -1;              // the frame
  Mat Phi, G0, G1;           // the deviation's exact discretisation (impedance.discretise)
  Mat Mi, kd, bd;            // Md^-1, Kd, Bd
  double kn = 0, dn = 0;     // posture stiffness and damping
  Vec home;                  // the posture (empty: the desired joint motion)
  double band = 0, max_damping = 0, ik_tol = 0, dt = 0;  // SINGULAR_BAND, MAX_DAMPING, IK_TOL
  int ik_iterations = 0;     // IK_ITERATIONS
};

struct CartesianRef {
  Robot* r;                  // a state of its own
  CartesianConstants k;
  int n, m, lin = 0;
  bool rot = false;
  Vec z, xi, q_r, dq_r, ddq_r;
  Matrix6x J6;
  Mat Jfull, J, Jp;

  CartesianRef(Robot* robot, CartesianConstants constants);
  void jacobian6(const Vec& q, Mat& J);
  void rows_of(const Mat& J, Mat& Jr) const;
  Vector6 bias(const Vec& q, const Vec& dq);
  double damping(const Mat& A);  // lambda^2 of damped_inverse from A = J J^T
  double damped_inverse(const Mat& J, Mat& Jp);
  void kinematics(const Vec& q, Eigen::Vector3d& p, Eigen::Matrix3d& R, Mat& J);
  void task(const Vec& q, const Vec& dq, const Vec& ddq, Eigen::Vector3d& p, Eigen::Matrix3d& R,
            Vec& v, Vec& a);
  void difference(const Eigen::Vector3d& p, const Eigen::Matrix3d& R, const Eigen::Vector3d& pq,
                  const Eigen::Matrix3d& Rq, Vec& e) const;
  void deviation(const Eigen::Vector3d& p, const Eigen::Matrix3d& R, const Vec& v, const Vec& a,
                 const Eigen::Vector3d& pd, const Eigen::Matrix3d& Rd, const Vec& vd,
                 const Vec& ad, Vec& z, Vec& dz, Vec& ddz) const;
  Vec force(const Vec& q, const Vec& tau_e);
  Vec force_at(const Vec& tau_e);
  void update(const Vec& qd, const Vec& dqd, const Vec& ddqd, const Vec& tau_e, const Vec& q,
              const Vec& dq, bool first);

 private:
  // the workspace of damping, damped_inverse, force_at and bias (sized once, no state): the same
  // decompositions and products as temporaries would be, without their allocations
  Mat A_, B_, Qm_, X_;
  Eigen::LLT<Mat> llt_;
  Eigen::HouseholderQR<Mat> qr_;
  Eigen::PartialPivLU<Mat> lu_;
  Eigen::Matrix<double, 1, Eigen::Dynamic, Eigen::RowMajor> work_;
  Vec jtau_, bias_v_, bias_b_;
  // update()'s: the force's admittance image, the desired task's velocity and acceleration, the
  // prediction, the deviation's halves, the reference task's v and a, the Gauss-Newton iterate
  // and its error, the reference's bias rows
  Vec xi_next_, vd_, ad_, q_pred_, dq_pred_, zz_, dz_, v_, a_, q_it_, e_, b_;
};

// clic.control.cartesian.TaskError: the Cartesian impedance error of logged ticks, J^T e_x
struct TaskError {
  CartesianRef ref;          // its kinematics (on a state of its own); z, xi, q_r unused
  Mat md;                    // Md
  TaskError(Robot* robot, CartesianConstants constants, Mat md);
  Vec operator()(const Vec& q, const Vec& dq, const Vec& ddq, const Vec& qd, const Vec& dqd,
                 const Vec& ddqd, const Vec& tau_e);

 private:
  Vec v_, a_, vd_, ad_, z_, dz_, ddz_;  // operator()'s workspace
};

struct Clic {
  Robot* r;
  std::unique_ptr<CartesianRef> cart;  // the reference's source when the target is Cartesian
  int n, p, pb;
  ClicConstants k;
  bool T_identity;
  // reference generator
  Vec state, xi;
  // filters
  Mat lpZ, Zprev;
  Vec lpy, tau_prev, u_prev;
  bool has_u = false;
  // CLIC.interaction's state: LP[e2], LP[tau_e], the noise variance of e2^T tau_e
  Vec bf_e, bf_t;
  double bf_var = 0.0;
  bool bf_started = false;
  // sliding window
  std::vector<Mat> Wbuf;
  std::vector<Vec> ybuf;
  long count = 0;
  Mat SQ, Ffirst, Q, F_new, F_next, Wt;  // F_next: the next oldest sample's; Wt: W^T, scratch
  Vec SN, Gfirst, N, G_new;
  // excitation
  bool has_Te = false;
  double Te = 0.0, lambda_min = 0.0, lambda_e = 0.0;
  long ticks = 0;
  Mat Qe;
  Vec Ne, theta_e;                 // theta_e = Qe^-1 Ne (the re-learning rule's reference)
  std::vector<double> rearms;      // the instants the re-learning rule re-armed the window
  double residual = 0.0;           // its last relative residual
  bool lu_valid = false;
  double lu_key = 0.0;
  Eigen::PartialPivLU<Mat> lu;
  // estimate and telemetry
  Vec theta, theta_logged, e2, beta, e_p;
  // workspace
  Mat Yb, Ypb, Yob, Y, Yp, Z, W, Qshift;
  Vec xi_next, st_next, dxi, ddq_r, e1, de1, phi1, phi2, Ytheta, grad, rhs;  // step()'s, sized once
  Vec cert;                   // x with x^T (Q - level) x <= 0 at the last failed test (empty: none)
  Vec qd_m, dqd_m, ddqd_m;    // the desired motion of the last step with a compiled Motion
  bool started = false;       // reset() has sized the state (the bindings refuse a step before)
  bool exceeds(double level);  // Excitation._exceeds: lambda_min(Q) > level
  SmallestEigenvalue smallest;  // lambda_min(Q) at the stride ticks and when the test passes

  Clic(Robot* robot, ClicConstants constants);
  void reset_state();
  void xi_of(const Vec& qd, const Vec& dqd, const Vec& ddqd, const Vec& tau_e, Vec& out) const;
  void regressors_for_W(const Vec& dq);
  void reset(const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd, const Vec& dqd,
             const Vec& ddqd);
  void window_push(const Mat& Wk, const Vec& yk);
  void excitation_push(double t, const Mat& Wk, const Vec& yk);
  void restart_window();
  void step(double t, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
            const Vec& dqd, const Vec& ddqd, Vec& u);
  void applied(const Vec& u);
  void set_theta(const Vec& theta_new);
  void telemetry(double* out) const;
};

// -- the world around the loop (clic.world.environments, sensors, drives, plant): environment, sensors,
// drives, Coulomb friction; settings from Python, the state carried from chunk to chunk -------
struct WorldSettings {     // bound with named fields and built by keyword, as ClicConstants
  Mat K, D;                 // (3, 3) linear part -K p - D v of the environment
  RowMat walls;             // (walls, width(WALL)): one row per wall
  bool sensors = false;     // measure through the sensors (else exactly)
  Vec res;                  // (n) encoder resolution (0: not quantised)
  double q_sigma = 0, dq_sigma = 0, f_sigma = 0;
  bool diff_velocity = false;
  double a_v = 0, a_f = 0;  // first-order filter weights
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  int delay_m = 0, delay_u = 0;
  Vec limit, rate;          // (n) torque and rate limits, or empty
  Vec coulomb;              // (n) Coulomb levels, or empty
  double v_c = 1.0;
};

struct World {
  WorldSettings s;
  Robot sensor;             // a state of the plant's model: J(q_m) of the measured tau_e
  bool linear = false;      // K or D nonzero
  // sensor state
  bool started = false;
  Vec q_prev, v_f;
  Eigen::Vector3d f_f;
  Mat ring_q, ring_dq, ring_tau, ring_f;  // the last delay_m + 1 measurements, by column
  Mat J3;                                 // workspace: the sensor state's frame Jacobian
  long measured = 0;
  // drive state
  Mat ring_u;
  long commanded = 0;
  Vec applied;
  bool has_applied = false;

  std::vector<int> wall_at, noise_at;     // offsets of WALL's and NOISE's parts

  World(std::shared_ptr<const Model> plant_model, WorldSettings settings);
  Eigen::Vector3d force(const Eigen::Vector3d& c, const Eigen::Vector3d& p,
                        const Eigen::Vector3d& v) const;
  // (q_m, dq_m, tau_m, f_m) of this tick, then the delayed ones the controller gets
  void measure(const Vec& q, const Vec& dq, const Eigen::Vector3d& f, const double* noise,
               double dt, int fid, bool has_force, Vec& qc, Vec& dqc, Vec& tauc,
               Eigen::Vector3d& fc);
  void apply(const Vec& u_cmd, double dt, Vec& u);
  void coulomb_torque(const Vec& dq, Vec& out) const;
};

// -- the loop (loop.cpp): ticks k0 .. k0 + count - 1 of a run of `ticks` ticks ---------------
struct ChunkIO {
  int k0, count, ticks, substeps, fid;
  double dt;
  double *q, *dq, *u_prev;                             // state in and out
  const double *desired, *f_tick, *f_stage, *noise;    // inputs (f_*, noise may be null)
  double *out, *u_out, *tau_out, *telem, *world_out;   // outputs
  int* done;                                           // [rows written, tick being computed]
};
// world_out: (count, width(WORLD_OUT, n))
void simulate(Robot& plant, Clic& ctrl, World& world, const ChunkIO& io);

}  // namespace clic
