// clic.native._kernel: the nanobind module over kernel.hpp. Arrays cross as numpy float64
// arrays (copied into Eigen for the small per-call vectors, mapped without copies for the
// loop's chunk buffers); the kernel's exceptions arrive as clic.errors classes.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <functional>
#include <initializer_list>
#include <optional>

#include "kernel.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using clic::Mat;
using clic::RowMat;
using clic::Vec;

namespace {

using Array = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using IntArray = nb::ndarray<int, nb::c_contig, nb::device::cpu>;

// Clic's per-tick calls: the vectors must have the robot's size and reset must have come first
// (the workspace is sized there); otherwise a clear error instead of reading out of bounds
void check_tick(const clic::Clic& c, const char* call,
                std::initializer_list<std::pair<const char*, const Vec*>> vectors,
                bool needs_reset = true) {
  for (const auto& [name, v] : vectors)
    if (v->size() != c.n)
      throw std::invalid_argument(std::string("Clic.") + call + ": " + name + " has " +
                                  std::to_string(v->size()) + " entries; the robot has n = " +
                                  std::to_string(c.n));
  if (needs_reset && !c.started)
    throw std::runtime_error(std::string("Clic.") + call +
                             " before reset: call reset(q, dq, tau_e, q_d, dq_d, ddq_d) first");
}

// a tick's result for Python: the torque and the telemetry row the tick left
std::pair<Vec, Vec> tick_result(const clic::Clic& c, Vec u) {
  Vec row(clic::width(clic::TELEMETRY, c.n, c.p));
  c.telemetry(row.data());
  return {std::move(u), std::move(row)};
}

// map a C++ exception type onto the clic.errors class of the same name
template <class E>
void translate(const nb::module_& errors, const char* name) {
  nb::object cls = errors.attr(name);
  cls.inc_ref();  // held for the life of the process (the translator keeps a borrowed pointer)
  nb::register_exception_translator(
      [](const std::exception_ptr& p, void* payload) {
        try {
          std::rethrow_exception(p);
        } catch (const E& e) {
          PyErr_SetString(static_cast<PyObject*>(payload), e.what());
        }
      },
      cls.ptr());
}

// a chunk buffer: C-contiguous float64 of exactly `size` entries
double* buffer(Array& a, size_t size, const char* name) {
  if (a.size() != size)
    throw std::invalid_argument(std::string("simulate: ") + name + " has " +
                                std::to_string(a.size()) + " entries, expected " +
                                std::to_string(size));
  return a.data();
}

const double* optional_buffer(std::optional<Array>& a, size_t size, const char* name) {
  return a ? buffer(*a, size, name) : nullptr;
}

// a settings struct bound with named fields and built by keyword: every field must be given
// and no other, so a forgotten, misspelt or misplaced number is a TypeError naming it; the
// class's FIELDS lists the names in declaration order
template <class T>
class Settings {
 public:
  Settings(nb::module_& m, const char* name, const char* doc)
      : cls_(m, name, doc), name_(name), fields_(std::make_shared<Table>()) {}

  template <class F>
  Settings& field(const char* name, F T::*member) {
    cls_.def_rw(name, member);
    fields_->emplace_back(name, [member](T& t, nb::handle h) { t.*member = nb::cast<F>(h); });
    return *this;
  }

  void done() {
    auto table = fields_;
    std::string cls = name_;
    cls_.def("__init__", [table, cls](T* self, const nb::kwargs& kw) {
      new (self) T();
      size_t used = 0;
      for (const auto& [name, set] : *table) {
        if (!kw.contains(name.c_str()))
          throw nb::type_error((cls + ": missing field " + name).c_str());
        try {
          set(*self, kw[name.c_str()]);
        } catch (const nb::cast_error&) {
          throw nb::type_error((cls + "." + name + ": wrong type " +
                                nb::cast<std::string>(nb::str(kw[name.c_str()].type())))
                                   .c_str());
        }
        ++used;
      }
      if (used != kw.size())
        for (auto [key, value] : kw) {
          std::string k = nb::cast<std::string>(key);
          bool known = false;
          for (const auto& f : *table) known = known || f.first == k;
          if (!known) throw nb::type_error((cls + ": no field " + k).c_str());
        }
    });
    nb::list names;
    for (const auto& f : *fields_) names.append(f.first);
    cls_.attr("FIELDS") = nb::tuple(names);
  }

 private:
  using Table = std::vector<std::pair<std::string, std::function<void(T&, nb::handle)>>>;
  nb::class_<T> cls_;
  std::string name_;
  std::shared_ptr<Table> fields_;
};

nb::list export_layout(const clic::Layout& layout) {
  nb::list parts;
  for (const auto& f : layout) parts.append(nb::make_tuple(f.name, std::string(1, f.size)));
  return parts;
}

}  // namespace

NB_MODULE(_kernel, m) {
  m.doc() = "clic's compiled kernel (see kernel.hpp): model, CLIC tick and closed loop";
  nb::module_ errors = nb::module_::import_("clic.errors");
  translate<clic::AssemblyError>(errors, "AssemblyError");
  translate<clic::NonFiniteError>(errors, "NonFiniteError");
  translate<clic::SingularInertiaError>(errors, "SingularInertiaError");
  translate<clic::FrameNotFoundError>(errors, "FrameNotFoundError");
  translate<clic::SimulationError>(errors, "SimulationError");

  m.attr("PINOCCHIO_VERSION") = CLIC_PINOCCHIO_VERSION;
  m.attr("TELEMETRY") = export_layout(clic::TELEMETRY);
  // the friction terms by code, as Robot::friction_columns reads them (clic.model.joint_terms)
  m.attr("FRICTION_TERMS") = nb::make_tuple("viscous", "coulomb", "offset");
  m.attr("WORLD_OUT") = export_layout(clic::WORLD_OUT);
  m.attr("OUT") = export_layout(clic::OUT);
  m.attr("DESIRED") = export_layout(clic::DESIRED);
  m.attr("STAGE") = export_layout(clic::STAGE);
  m.attr("NOISE") = export_layout(clic::NOISE);
  m.attr("WALL") = export_layout(clic::WALL);
  nb::list laws;
  for (const char* law : clic::WALL_LAWS) laws.append(law);
  m.attr("WALL_LAWS") = nb::tuple(laws);

  using clic::Tolerances;
  Settings<Tolerances>(m, "Tolerances", "clic.model.closure's and clic.model.state's numerical settings")
      .field("singular_rtol", &Tolerances::singular_rtol)
      .field("noise_ulps", &Tolerances::noise_ulps)
      .field("residual_floor_ulps", &Tolerances::residual_floor_ulps)
      .field("assembly_fail_tol", &Tolerances::assembly_fail_tol)
      .field("continuation_step", &Tolerances::continuation_step)
      .field("min_continuation_step", &Tolerances::min_continuation_step)
      .field("fold_probe_step", &Tolerances::fold_probe_step)
      .field("kappa_canonical", &Tolerances::kappa_canonical)
      .field("max_jump", &Tolerances::max_jump)
      .field("polarisation_balance", &Tolerances::polarisation_balance)
      .field("max_newton", &Tolerances::max_newton)
      .field("max_continuation_solves", &Tolerances::max_continuation_solves)
      .done();

  using clic::ClicConstants;
  Settings<ClicConstants>(m, "ClicConstants", "What the CLIC tick needs, computed once in Python")
      .field("T", &ClicConstants::T)
      .field("k1", &ClicConstants::k1)
      .field("gamma", &ClicConstants::gamma)
      .field("k_p", &ClicConstants::k_p)
      .field("eps", &ClicConstants::eps)
      .field("alpha", &ClicConstants::alpha)
      .field("rho", &ClicConstants::rho)
      .field("dt", &ClicConstants::dt)
      .field("rate", &ClicConstants::rate)
      .field("relearn", &ClicConstants::relearn)
      .field("k2", &ClicConstants::k2)
      .field("md", &ClicConstants::md)
      .field("bd", &ClicConstants::bd)
      .field("kd", &ClicConstants::kd)
      .field("theta0", &ClicConstants::theta0)
      .field("encourage", &ClicConstants::encourage)
      .field("learn_applied", &ClicConstants::learn_applied)
      .field("beta_filtered", &ClicConstants::beta_filtered)
      .field("beta_deadzone", &ClicConstants::beta_deadzone)
      .field("beta_a", &ClicConstants::beta_a)
      .field("beta_kappa", &ClicConstants::beta_kappa)
      .field("noise_w", &ClicConstants::noise_w)
      .field("rule_max", &ClicConstants::rule_max)
      .field("stride", &ClicConstants::stride)
      .field("window", &ClicConstants::window)
      .field("Phi", &ClicConstants::Phi)
      .field("G0", &ClicConstants::G0)
      .field("G1", &ClicConstants::G1)
      .field("decay", &ClicConstants::decay)
      .field("b_zoh", &ClicConstants::b_zoh)
      .field("b0", &ClicConstants::b0)
      .field("b1", &ClicConstants::b1)
      .done();

  using clic::WorldSettings;
  Settings<WorldSettings>(m, "WorldSettings", "The world around the loop: environment, sensors, drives")
      .field("K", &WorldSettings::K)
      .field("D", &WorldSettings::D)
      .field("walls", &WorldSettings::walls)
      .field("sensors", &WorldSettings::sensors)
      .field("res", &WorldSettings::res)
      .field("q_sigma", &WorldSettings::q_sigma)
      .field("dq_sigma", &WorldSettings::dq_sigma)
      .field("f_sigma", &WorldSettings::f_sigma)
      .field("diff_velocity", &WorldSettings::diff_velocity)
      .field("a_v", &WorldSettings::a_v)
      .field("a_f", &WorldSettings::a_f)
      .field("bias", &WorldSettings::bias)
      .field("delay_m", &WorldSettings::delay_m)
      .field("delay_u", &WorldSettings::delay_u)
      .field("limit", &WorldSettings::limit)
      .field("rate", &WorldSettings::rate)
      .field("coulomb", &WorldSettings::coulomb)
      .field("v_c", &WorldSettings::v_c)
      .done();

  nb::class_<clic::Model>(m, "Model", "The immutable description of a robot (clic.model.description.RobotModel).")
      .def(nb::new_([](const nb::bytes& text, int n, std::vector<int> ind, std::vector<int> pas,
                       std::vector<int> rev, std::vector<std::pair<int, int>> pairs,
                       const Vec& damping, const Vec& coulomb, const Vec& offset, double v_c,
                       std::vector<int> fric, std::vector<int> kinds, std::vector<int> ii,
                       std::vector<int> fi, std::vector<int> ai, const clic::Tolerances& tl,
                       const Vec& q0, const Vec& x0, const Mat& S0) {
             return std::make_shared<clic::Model>(
                 std::string(text.c_str(), text.size()), n, std::move(ind), std::move(pas),
                 std::move(rev), std::move(pairs), damping, coulomb, offset, v_c,
                 std::move(fric), std::move(kinds), std::move(ii), std::move(fi), std::move(ai),
                 tl, q0, x0, S0);
           }),
           nb::kw_only(), "text"_a, "n"_a, "independent"_a, "passive"_a, "revolute"_a, "pairs"_a,
           "damping"_a, "coulomb"_a, "offset"_a, "coulomb_velocity"_a, "friction_joints"_a,
           "friction_terms"_a, "inertial_columns"_a, "friction_columns"_a, "armature_columns"_a,
           "tolerances"_a, "q0"_a, "x0"_a, "S0"_a)
      .def_ro("n", &clic::Model::n)
      .def_ro("nv", &clic::Model::nv)
      .def_ro("base_parameters", &clic::Model::pb)
      .def_prop_ro("nframes", [](const clic::Model& M) { return (int)M.model.nframes; });

  // kept_placements=False for one call: Pinocchio's whole passes (Robot::use_kept), the check
  // of the passes on kept placements
  struct UseKept {
    clic::Robot& r;
    UseKept(clic::Robot& robot, bool on) : r(robot) { r.use_kept = on; }
    ~UseKept() { r.use_kept = true; }
  };
  nb::class_<clic::Robot>(m, "Robot", "One state of a model: Pinocchio data and the assembly.")
      .def(nb::init<std::shared_ptr<clic::Model>>(), "model"_a)
      .def_ro("kept_passes", &clic::Robot::kept_passes,
              "how many bias, RNEA, CRBA and joint-torque regressor recursions ran on kept "
              "placements")
      .def("full_configuration",
           [](clic::Robot& r, const Vec& q) {
             r.at(q);
             return std::make_pair(Vec(r.a.x), RowMat(r.a.S));
           },
           "q"_a, "(x, S) at q: the tree configuration and the tangent map")
      .def("regressors",
           [](clic::Robot& r, const Vec& q, const Vec& dq, const Vec& phi1, const Vec& phi2,
              bool with_W, bool kept_placements) {
             r.at(q);
             const UseKept scope(r, kept_placements);
             Mat Y(r.n, r.M.pb), Yp, Yo;
             r.regressor(dq, phi1, phi2, Y);
             if (with_W) {
               Yp.resize(r.n, r.M.pb);
               Yo.resize(r.n, r.M.pb);
               r.momentum_remaining(dq, Yp, Yo);
             }
             return nb::make_tuple(RowMat(Y), RowMat(Yp), RowMat(Yo));
           },
           "q"_a, "dq"_a, "phi1"_a, "phi2"_a, "with_W"_a, "kept_placements"_a = true,
           "Slotine-Li Y and (with_W) the momentum and remaining regressors, base columns "
           "(kept_placements=False: Pinocchio's whole passes, not the placements kept with the "
           "assembly)")
      .def("closure_jacobian",
           [](clic::Robot& r, const Vec& q, bool pinocchio_call) {
             if (q.size() != r.n)
               throw std::invalid_argument("closure_jacobian: q needs " + std::to_string(r.n) +
                                           " values");
             r.at(q);
             r.closure_pass(r.a.x);
             r.jacobian(pinocchio_call);
             return RowMat(r.Jc);
           },
           "q"_a, "pinocchio_call"_a = false,
           "the closure points' Jacobian d(p_parent - p_child)/dx at the assembly of q, (3 x "
           "pairs, nv), as the Newton pass computes it (pinocchio_call=True: from Pinocchio's "
           "getFrameJacobian, the check of the direct rows)")
      .def("acceleration_bias",
           [](clic::Robot& r, const Vec& q, const Vec& dq, bool kept_placements) {
             if (q.size() != r.n || dq.size() != r.n)
               throw std::invalid_argument("acceleration_bias: q and dq need " +
                                           std::to_string(r.n) + " values each");
             r.at(q);
             const UseKept scope(r, kept_placements);
             Vec b;
             r.bias(Vec(r.a.S * dq), b);
             return b;
           },
           "q"_a, "dq"_a, "kept_placements"_a = true,
           "b(x, S dq): the tree acceleration with ddx = S ddq + b (kept_placements=False: "
           "from a whole kinematic pass, not the placements kept with the assembly)")
      .def("tangent_rate",
           [](clic::Robot& r, const Vec& q, const Vec& dq) {
             if (q.size() != r.n || dq.size() != r.n)
               throw std::invalid_argument("tangent_rate: q and dq need " +
                                           std::to_string(r.n) + " values each");
             r.at(q);
             Mat Yp(r.n, r.M.pb), Yo(r.n, r.M.pb);
             r.momentum_remaining(dq, Yp, Yo);  // its kinematic pass computes S'
             if (!r.M.closed) return RowMat(RowMat::Zero(r.nv, r.n));
             return RowMat(r.Sdot);
           },
           "q"_a, "dq"_a,
           "S' = dS/dt at (q, dq), (nv, n), as the remaining regressor computes it (zero on a "
           "tree)")
      .def("forward_dynamics",
           [](clic::Robot& r, const Vec& q, const Vec& dq, const Vec& tau, bool kept_placements) {
             const UseKept scope(r, kept_placements);
             Vec a;
             r.forward_dynamics(q, dq, tau, a);
             return a;
           },
           "q"_a, "dq"_a, "tau"_a, "kept_placements"_a = true)
      .def("frame_jacobian3",
           [](clic::Robot& r, const Vec& q, int frame) {
             Mat J3;
             r.frame_jacobian3(q, frame, J3);
             return RowMat(J3);
           },
           "q"_a, "frame"_a)
      .def("frame_state",
           [](clic::Robot& r, const Vec& q, int frame) {
             Mat J3;
             r.frame_jacobian3(q, frame, J3);
             return std::make_pair(RowMat(J3), Vec(r.data.oMf[frame].translation()));
           },
           "q"_a, "frame"_a, "(J3, p): the frame's linear Jacobian and its world position");

  using clic::CartesianConstants;
  Settings<CartesianConstants>(m, "CartesianConstants",
                               "What the Cartesian reference needs, computed once in Python")
      .field("rows", &CartesianConstants::rows)
      .field("fid", &CartesianConstants::fid)
      .field("Phi", &CartesianConstants::Phi)
      .field("G0", &CartesianConstants::G0)
      .field("G1", &CartesianConstants::G1)
      .field("Mi", &CartesianConstants::Mi)
      .field("kd", &CartesianConstants::kd)
      .field("bd", &CartesianConstants::bd)
      .field("kn", &CartesianConstants::kn)
      .field("dn", &CartesianConstants::dn)
      .field("home", &CartesianConstants::home)
      .field("band", &CartesianConstants::band)
      .field("max_damping", &CartesianConstants::max_damping)
      .field("ik_tol", &CartesianConstants::ik_tol)
      .field("ik_iterations", &CartesianConstants::ik_iterations)
      .field("dt", &CartesianConstants::dt)
      .done();

  // keep_alive<0, N>: nb::new_ hands its extras to __new__(cls, ...), whose result is the new
  // object (a nurse of 1 there would be the class, which then holds the robot for ever), and to
  // __init__, where the result is None and the rule does nothing
  nb::class_<clic::TaskError>(m, "TaskError",
                             "clic.control.cartesian.TaskError, compiled: e = J^T e_x of logged ticks")
      .def(nb::new_([](clic::Robot& robot, CartesianConstants cartesian, const Mat& md) {
             return new clic::TaskError(&robot, std::move(cartesian), md);
           }),
           "robot"_a, "cartesian"_a, "md"_a, nb::keep_alive<0, 2>(),
           "on the state `robot` (a state of its own); Md of the target")
      .def("rows",
           [](clic::TaskError& te, const RowMat& q, const RowMat& dq, const RowMat& ddq,
              const RowMat& qd, const RowMat& dqd, const RowMat& ddqd, const RowMat& tau_e) {
             const Eigen::Index count = q.rows(), n = te.ref.n;
             const std::pair<const char*, const RowMat*> series[] = {
                 {"q", &q}, {"dq", &dq}, {"ddq", &ddq}, {"q_d", &qd}, {"dq_d", &dqd},
                 {"ddq_d", &ddqd}, {"tau_e", &tau_e}};
             for (const auto& [name, x] : series)
               if (x->rows() != count || x->cols() != n)
                 throw std::invalid_argument(
                     std::string("TaskError.rows: ") + name + " has shape (" +
                     std::to_string(x->rows()) + ", " + std::to_string(x->cols()) + "), expected (" +
                     std::to_string(count) + ", " + std::to_string(n) + "): one row per tick");
             RowMat e(count, n);
             Vec row[7];  // one tick's q, dq, ddq, q_d, dq_d, ddq_d, tau_e
             for (Eigen::Index i = 0; i < count; ++i) {
               for (int s = 0; s < 7; ++s) row[s] = series[s].second->row(i).transpose();
               e.row(i) = te(row[0], row[1], row[2], row[3], row[4], row[5], row[6]).transpose();
             }
             return e;
           },
           "q"_a, "dq"_a, "ddq"_a, "q_d"_a, "dq_d"_a, "ddq_d"_a, "tau_e"_a,
           "e of every row (tick): the same as TaskError.error on them");

  nb::class_<clic::Motion>(m, "Motion",
                           "a desired motion of clic.control.trajectory's families, evaluated "
                           "in the kernel (clic.control.native_motion.compile_motion builds one)")
      .def_static("sines", &clic::Motion::sines, "center"_a, "a0"_a, "a1"_a, "a2"_a, "w"_a,
                  "phase"_a,
                  "SumOfSines: q = center + sum a0 sin(w t + phase), dq = sum a1 cos(...), "
                  "ddq = sum a2 sin(...), coefficients (n, K)")
      .def_static("paper", &clic::Motion::paper, "PaperTrajectory, Eq. (37)")
      .def_static("phased", &clic::Motion::phased, "first"_a, "second"_a, "t_switch"_a,
                  "blend"_a, "Phased: first, then second, blended over blend seconds")
      .def_static("sum", &clic::Motion::sum, "first"_a, "second"_a, "Sum: first + second")
      .def_ro("n", &clic::Motion::n)
      .def("at",
           [](const clic::Motion& mo, double t) {
             Vec q, dq, ddq;
             mo.at(t, q, dq, ddq);
             return std::make_tuple(q, dq, ddq);
           },
           "t"_a, "(q_d, dq_d, ddq_d) at t")
      .def("sample",
           [](const clic::Motion& mo, const Vec& t) {
             RowMat q(t.size(), mo.n), dq(t.size(), mo.n), ddq(t.size(), mo.n);
             Vec a, b, c;
             for (Eigen::Index i = 0; i < t.size(); ++i) {
               mo.at(t[i], a, b, c);
               q.row(i) = a.transpose(); dq.row(i) = b.transpose(); ddq.row(i) = c.transpose();
             }
             return std::make_tuple(q, dq, ddq);
           },
           "t"_a, "(len(t), n) arrays q_d, dq_d, ddq_d at every time of t");

  nb::class_<clic::Clic>(m, "Clic", "The CLIC tick (clic.control.clic.CLIC), compiled.")
      .def(nb::new_([](clic::Robot& robot, clic::ClicConstants constants) {
             return new clic::Clic(&robot, std::move(constants));
           }),
           "robot"_a, "constants"_a, nb::keep_alive<0, 2>())
      .def(nb::new_([](clic::Robot& robot, clic::ClicConstants constants, clic::Robot& reference,
                       CartesianConstants cartesian) {
             auto* c = new clic::Clic(&robot, std::move(constants));
             c->cart = std::make_unique<clic::CartesianRef>(&reference, std::move(cartesian));
             return c;
           }),
           "robot"_a, "constants"_a, "reference"_a, "cartesian"_a, nb::keep_alive<0, 2>(),
           nb::keep_alive<0, 4>(),
           "with a Cartesian target: q_r from clic.control.cartesian.CartesianReference, on "
           "the state `reference` (a state of the controller's model of its own)")
      .def("reset",
           [](clic::Clic& c, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
              const Vec& dqd, const Vec& ddqd) {
             check_tick(c, "reset", {{"q", &q}, {"dq", &dq}, {"tau_e", &tau_e}, {"q_d", &qd},
                                     {"dq_d", &dqd}, {"ddq_d", &ddqd}}, false);
             c.reset(q, dq, tau_e, qd, dqd, ddqd);
           },
           "q"_a, "dq"_a, "tau_e"_a, "q_d"_a, "dq_d"_a, "ddq_d"_a)
      .def("step",
           [](clic::Clic& c, double t, const Vec& q, const Vec& dq, const Vec& tau_e,
              const Vec& qd, const Vec& dqd, const Vec& ddqd) {
             check_tick(c, "step", {{"q", &q}, {"dq", &dq}, {"tau_e", &tau_e}, {"q_d", &qd},
                                    {"dq_d", &dqd}, {"ddq_d", &ddqd}});
             Vec u;
             c.step(t, q, dq, tau_e, qd, dqd, ddqd, u);
             return tick_result(c, std::move(u));
           },
           "t"_a, "q"_a, "dq"_a, "tau_e"_a, "q_d"_a, "dq_d"_a, "ddq_d"_a,
           "(u, telemetry row) for the period starting at t, then the parameter update")
      .def("step_motion",
           [](clic::Clic& c, const clic::Motion& motion, double t, const Vec& q, const Vec& dq,
              const Vec& tau_e) {
             if (motion.n != c.n)
               throw std::invalid_argument("Clic.step_motion: the motion moves " +
                                           std::to_string(motion.n) + " joints, the robot has " +
                                           std::to_string(c.n));
             check_tick(c, "step_motion", {{"q", &q}, {"dq", &dq}, {"tau_e", &tau_e}});
             motion.at(t, c.qd_m, c.dqd_m, c.ddqd_m);
             Vec u;
             c.step(t, q, dq, tau_e, c.qd_m, c.dqd_m, c.ddqd_m, u);
             return tick_result(c, std::move(u));
           },
           "motion"_a, "t"_a, "q"_a, "dq"_a, "tau_e"_a,
           "step with the desired motion at t from `motion` (a compiled one): no call back "
           "into Python; the desired it used is `last_desired`")
      .def_prop_ro("last_desired",
                   [](const clic::Clic& c) {
                     return std::make_tuple(Vec(c.qd_m), Vec(c.dqd_m), Vec(c.ddqd_m));
                   },
                   "(q_d, dq_d, ddq_d) of the last step_motion (empty before one)")
      .def("applied", [](clic::Clic& c, const Vec& u) { c.applied(u); }, "u"_a,
           "the torque that acts over the period just commanded (learn_from='applied')")
      .def_prop_rw("theta", [](const clic::Clic& c) { return Vec(c.theta); },
                   [](clic::Clic& c, const Vec& th) { c.set_theta(th); })
      .def_ro("p", &clic::Clic::p)
      .def("_window_push",
           [](clic::Clic& c, const Mat& W, const Vec& y) {
             if (W.rows() != c.n || W.cols() != c.p || y.size() != c.n)
               throw std::invalid_argument("_window_push: W must be (n, p) = (" +
                                           std::to_string(c.n) + ", " + std::to_string(c.p) +
                                           ") and y (n,)");
             c.window_push(W, y);
           },
           "W"_a, "y"_a, "for tests: push one sample into the sliding window (SlidingWindow.push)")
      .def("_window_sums",
           [](const clic::Clic& c) {
             Mat Q = c.Q.selfadjointView<Eigen::Lower>();
             return nb::make_tuple(Q, Vec(c.N), c.count);
           },
           "for tests: the window's (Q, N, samples pushed), Q whole from its lower triangle")
      .def_ro("rearms", &clic::Clic::rearms, "instants the re-learning rule re-armed the window")
      .def_ro("residual", &clic::Clic::residual, "the re-learning rule's last relative residual");

  nb::class_<clic::World>(m, "World",
                          "The world around the loop (loop.cpp): environment, sensors, drives")
      .def(nb::new_([](std::shared_ptr<clic::Model> model, clic::WorldSettings settings) {
             return new clic::World(std::move(model), std::move(settings));
           }),
           "model"_a, "settings"_a);

  m.def("small_svd", [](const Mat& A) {
    if (A.rows() < A.cols() || A.cols() == 0 || !A.allFinite())
      throw std::invalid_argument("small_svd: A must be finite, with at least as many rows as "
                                  "columns (a passive closure Jacobian)");
    clic::SmallSVD svd;
    svd.compute(A);
    return nb::make_tuple(svd.U, svd.s, svd.V);
  }, "A"_a, "(U, s, V) with A = U diag(s) V^T, thin, s descending: the closure's passive "
            "Jacobian's SVD (robot.cpp, one-sided Jacobi), for finite A of O(1) entries, rows >= columns");
  m.def("window_gram", [](const Mat& W, const Mat& F, bool add) {
    if (W.size() == 0 || F.rows() != W.cols() || F.cols() != W.cols())
      throw std::invalid_argument("window_gram: W must be non-empty (n x p) and F p x p");
    Mat out = F, Wt;
    if (add) clic::gram_lower<true>(W, Wt, out);
    else clic::gram_lower<false>(W, Wt, out);
    return out;
  }, "W"_a, "F"_a, "add"_a = false,
     "F with its lower triangle set to (add: increased by) W^T W, each entry summed over W's rows "
     "in order from +0, as the sliding window's sums take it (controller.cpp); the upper triangle "
     "is F's");
  m.def("smallest_eigenvalue", [](const Mat& Q) {
    if (Q.rows() != Q.cols() || Q.rows() == 0)
      throw std::invalid_argument("smallest_eigenvalue: Q must be a non-empty square matrix");
    clic::SmallestEigenvalue smallest;
    return smallest(Q);
  }, "Q"_a, "lambda_min of a symmetric Q from its lower triangle, as the window's T_e search "
            "takes it (smallest_eigenvalue.cpp): numpy.linalg.eigvalsh(Q)[0] to rounding");
  m.def("profile_start", [] {
    clic::Profile& p = clic::profile();
    p = clic::Profile();
    p.on = true;
  }, "Time the kernel's parts on this thread from now on (exclusive nanoseconds per part)");
  m.def("profile_stop", [] {
    clic::Profile& p = clic::profile();
    p.on = false;
    nb::dict out;
    for (int k = 0; k < clic::Profile::COUNT; ++k) out[clic::Profile::NAMES[k]] = p.ns[k] * 1e-9;
    out["ticks"] = p.ticks;
    out["assemblies"] = p.assemblies;
    out["reference_walks"] = p.reference_walks;
    out["solves"] = p.solves;
    out["iterations"] = p.iterations;
    out["te_tests"] = p.te_tests;
    out["te_certified"] = p.te_certified;
    out["eigensolves"] = p.eigensolves;
    p = clic::Profile();
    return out;
  }, "Stop timing; {part: seconds, 'ticks': ticks simulated} since profile_start");

  m.def("simulate",
        [](clic::Robot& plant, clic::Clic& ctrl, clic::World& world, int k0, int count, int ticks,
           double dt, int substeps, int frame, Array q, Array dq, Array u_prev, Array desired,
           std::optional<Array> f_tick, std::optional<Array> f_stage, std::optional<Array> noise,
           Array out, Array u_out, Array tau_out, Array telem, Array world_out, IntArray done) {
          const size_t n = plant.n, c = count;
          if (count < 1 || k0 < 0 || k0 + count > ticks || substeps < 1 || !(dt > 0))
            throw std::invalid_argument("simulate: bad chunk bounds, substeps or dt");
          if (done.size() != 2) throw std::invalid_argument("simulate: done has 2 entries");
          if (ctrl.r->n != plant.n || world.sensor.n != plant.n)
            throw std::invalid_argument("simulate: plant, controller and world sizes");
          const size_t tw = clic::width(clic::TELEMETRY, plant.n, ctrl.p);
          clic::ChunkIO io{k0, count, ticks, substeps, frame, dt,
                           buffer(q, n, "q"), buffer(dq, n, "dq"), buffer(u_prev, n, "u_prev"),
                           buffer(desired, c * clic::width(clic::DESIRED, plant.n), "desired"),
                           optional_buffer(f_tick, c * 3, "f_tick"),
                           optional_buffer(f_stage, c * substeps * clic::width(clic::STAGE, 0), "f_stage"),
                           optional_buffer(noise, c * clic::width(clic::NOISE, plant.n), "noise"),
                           buffer(out, c * clic::width(clic::OUT, plant.n), "out"),
                           buffer(u_out, c * n, "u_out"),
                           buffer(tau_out, c * n, "tau_out"), buffer(telem, c * tw, "telem"),
                           buffer(world_out, c * clic::width(clic::WORLD_OUT, plant.n), "world_out"),
                           done.data()};
          if ((io.f_tick == nullptr) != (io.f_stage == nullptr))
            throw std::invalid_argument("simulate: f_tick and f_stage go together");
          if ((io.noise != nullptr) != world.s.sensors)
            throw std::invalid_argument("simulate: noise goes with the world's sensors");
          nb::gil_scoped_release release;  // the chunk runs without the interpreter
          clic::simulate(plant, ctrl, world, io);
        },
        "plant"_a, "controller"_a, "world"_a, "k0"_a, "count"_a, "ticks"_a, "dt"_a, "substeps"_a,
        "frame"_a, "q"_a, "dq"_a, "u_prev"_a, "desired"_a, "f_tick"_a.none(), "f_stage"_a.none(),
        "noise"_a.none(), "out"_a, "u_out"_a, "tau_out"_a, "telem"_a, "world_out"_a, "done"_a,
        "Ticks k0 .. k0 + count - 1 of the closed loop (loop.cpp), into the given buffers");
}
