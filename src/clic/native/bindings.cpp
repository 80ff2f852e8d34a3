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

double tol(const nb::dict& d, const char* key) {
  if (!d.contains(key)) throw std::invalid_argument(std::string("tolerances: missing ") + key);
  return nb::cast<double>(d[key]);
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
  nb::list fields;
  for (const auto& f : clic::TELEMETRY) fields.append(nb::make_tuple(f.name, std::string(1, f.size)));
  m.attr("TELEMETRY") = fields;

  nb::class_<clic::Model>(m, "Model", "The immutable description of a robot (clic.model.RobotModel).")
      .def(nb::new_([](const nb::bytes& text, int n, std::vector<int> ind, std::vector<int> pas,
                       std::vector<int> rev, std::vector<std::pair<int, int>> pairs,
                       const Vec& damping, std::vector<int> fric, std::vector<int> ii,
                       std::vector<int> fi, const nb::dict& t, const Vec& q0, const Vec& x0,
                       const Mat& S0) {
             clic::Tolerances tl{tol(t, "singular_rtol"), tol(t, "noise_ulps"),
                                 tol(t, "residual_floor_ulps"), tol(t, "assembly_fail_tol"),
                                 tol(t, "continuation_step"), tol(t, "min_continuation_step"),
                                 tol(t, "fold_probe_step"), tol(t, "kappa_canonical"),
                                 tol(t, "max_jump"), tol(t, "polarisation_balance"),
                                 (int)tol(t, "max_newton"), (int)tol(t, "max_continuation_solves")};
             return std::make_shared<clic::Model>(
                 std::string(text.c_str(), text.size()), n, std::move(ind), std::move(pas),
                 std::move(rev), std::move(pairs), damping, std::move(fric), std::move(ii),
                 std::move(fi), tl, q0, x0, S0);
           }),
           "text"_a, "n"_a, "independent"_a, "passive"_a, "revolute"_a, "pairs"_a, "damping"_a,
           "friction_joints"_a, "inertial_columns"_a, "friction_columns"_a, "tolerances"_a,
           "q0"_a, "x0"_a, "S0"_a)
      .def_ro("n", &clic::Model::n)
      .def_ro("nv", &clic::Model::nv)
      .def_ro("base_parameters", &clic::Model::pb)
      .def_prop_ro("nframes", [](const clic::Model& M) { return (int)M.model.nframes; });

  nb::class_<clic::Robot>(m, "Robot", "One state of a model: Pinocchio data and the assembly.")
      .def(nb::init<std::shared_ptr<clic::Model>>(), "model"_a)
      .def("full_configuration",
           [](clic::Robot& r, const Vec& q) {
             r.at(q);
             return std::make_pair(Vec(r.a.x), RowMat(r.a.S));
           },
           "q"_a, "(x, S) at q: the tree configuration and the tangent map")
      .def("regressors",
           [](clic::Robot& r, const Vec& q, const Vec& dq, const Vec& phi1, const Vec& phi2,
              bool with_W) {
             r.at(q);
             Mat Y(r.n, r.M.pb), Yp, Yo;
             r.regressor(dq, phi1, phi2, Y);
             if (with_W) {
               Yp.resize(r.n, r.M.pb);
               Yo.resize(r.n, r.M.pb);
               r.momentum_remaining(dq, Yp, Yo);
             }
             return nb::make_tuple(RowMat(Y), RowMat(Yp), RowMat(Yo));
           },
           "q"_a, "dq"_a, "phi1"_a, "phi2"_a, "with_W"_a,
           "Slotine-Li Y and (with_W) the momentum and remaining regressors, base columns")
      .def("forward_dynamics",
           [](clic::Robot& r, const Vec& q, const Vec& dq, const Vec& tau) {
             Vec a;
             r.forward_dynamics(q, dq, tau, a);
             return a;
           },
           "q"_a, "dq"_a, "tau"_a)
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

  nb::class_<clic::Clic>(m, "Clic", "The CLIC tick (clic.controllers.clic.CLIC), compiled.")
      .def(nb::new_([](clic::Robot& robot, const Mat& T, double k1, const Vec& k2, double gamma,
                       double kp, double rate, double relearn, double eps, double alpha, double rho, bool encourage,
                       bool rule_max, int stride, int window, double dt, const Mat& Phi,
                       const Mat& G0, const Mat& G1, const Vec& md, const Vec& bd, const Vec& kd,
                       const Vec& filt, const Vec& theta0) {
             if (filt.size() != 4) throw std::invalid_argument("filter weights: 4 numbers");
             clic::ClicConstants c{T, k1, gamma, kp, eps, alpha, rho, dt, rate, relearn, k2, md, bd, kd, theta0,
                                   encourage, rule_max, stride, window, Phi, G0, G1,
                                   filt[0], filt[1], filt[2], filt[3]};
             return new clic::Clic(&robot, std::move(c));
           }),
           "robot"_a, "T"_a, "k1"_a, "k2"_a, "gamma"_a, "k_p"_a, "rate"_a, "relearn"_a, "eps"_a, "alpha"_a, "rho"_a,
           "encourage"_a, "rule_max"_a, "stride"_a, "window"_a, "dt"_a, "Phi"_a, "G0"_a, "G1"_a,
           "md"_a, "bd"_a, "kd"_a, "filter"_a, "theta0"_a, nb::keep_alive<1, 2>())
      .def("reset",
           [](clic::Clic& c, const Vec& q, const Vec& dq, const Vec& tau_e, const Vec& qd,
              const Vec& dqd, const Vec& ddqd) { c.reset(q, dq, tau_e, qd, dqd, ddqd); },
           "q"_a, "dq"_a, "tau_e"_a, "q_d"_a, "dq_d"_a, "ddq_d"_a)
      .def("step",
           [](clic::Clic& c, double t, const Vec& q, const Vec& dq, const Vec& tau_e,
              const Vec& qd, const Vec& dqd, const Vec& ddqd) {
             Vec u;
             c.step(t, q, dq, tau_e, qd, dqd, ddqd, u);
             Vec row(clic::telemetry_width(c.n, c.p));
             c.telemetry(row.data());
             return std::make_pair(u, row);
           },
           "t"_a, "q"_a, "dq"_a, "tau_e"_a, "q_d"_a, "dq_d"_a, "ddq_d"_a,
           "(u, telemetry row) for the period starting at t, then the parameter update")
      .def_prop_rw("theta", [](const clic::Clic& c) { return Vec(c.theta); },
                   [](clic::Clic& c, const Vec& th) { c.set_theta(th); })
      .def_ro("p", &clic::Clic::p)
      .def_ro("rearms", &clic::Clic::rearms, "instants the re-learning rule re-armed the window")
      .def_ro("residual", &clic::Clic::residual, "the re-learning rule's last relative residual");

  nb::class_<clic::World>(m, "World",
                          "The world around the loop (loop.cpp): environment, sensors, drives")
      .def(nb::new_([](std::shared_ptr<clic::Model> model, const Mat& K, const Mat& D,
                       const Mat& walls, bool sensors, const Vec& res, double q_sigma,
                       double dq_sigma, double f_sigma, bool diff_velocity, double a_v, double a_f,
                       const Vec& bias, int delay_m, int delay_u, const Vec& limit,
                       const Vec& rate, const Vec& coulomb, double v_c) {
             if (bias.size() != 3) throw std::invalid_argument("kernel world: bias has 3 entries");
             clic::WorldSettings w{K, D, RowMat(walls), sensors, res, q_sigma, dq_sigma, f_sigma,
                                   diff_velocity, a_v, a_f, Eigen::Vector3d(bias), delay_m,
                                   delay_u, limit, rate, coulomb, v_c};
             return new clic::World(std::move(model), std::move(w));
           }),
           "model"_a, "K"_a, "D"_a, "walls"_a, "sensors"_a, "res"_a, "q_sigma"_a, "dq_sigma"_a,
           "f_sigma"_a, "diff_velocity"_a, "a_v"_a, "a_f"_a, "bias"_a, "delay_m"_a, "delay_u"_a,
           "limit"_a, "rate"_a, "coulomb"_a, "v_c"_a);
  m.def("world_width", &clic::world_width, "n"_a);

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
          const size_t tw = clic::telemetry_width(plant.n, ctrl.p);
          clic::ChunkIO io{k0, count, ticks, substeps, frame, dt,
                           buffer(q, n, "q"), buffer(dq, n, "dq"), buffer(u_prev, n, "u_prev"),
                           buffer(desired, c * 3 * n, "desired"),
                           optional_buffer(f_tick, c * 3, "f_tick"),
                           optional_buffer(f_stage, c * substeps * 9, "f_stage"),
                           optional_buffer(noise, c * (2 * n + 3), "noise"),
                           buffer(out, c * 3 * n, "out"), buffer(u_out, c * n, "u_out"),
                           buffer(tau_out, c * n, "tau_out"), buffer(telem, c * tw, "telem"),
                           buffer(world_out, c * clic::world_width(plant.n), "world_out"),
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
