// The sampled-data loop of clic.sim.simulator.Simulator.run for a CLIC controller, by chunks of ticks
// (clic.sim.native_loop drives it: progress, Ctrl-C, bounded memory and the plant's changes
// between chunks), and the world around it (World: clic.world.environments' walls and springs,
// clic.world.sensors' MeasurementChain, clic.world.drives' ActuatorChain, clic.world.plant's Coulomb
// friction).
//   desired: (count, 3n) q_d, dq_d, ddq_d
//   f_tick:  (count, 3) the environment's time part c(t) at every tick; f_stage: (count,
//            substeps, 3, 3) at the RK4 stage times t + j h + {0, h/2, h}, exactly as the Python
//            loop evaluates them; both null: no environment
//   noise:   (count, width(NOISE, n)) standard normal draws per tick, or null (no sensors)
//   out:     (count, 3n) q, dq, ddq; u_out, tau_out: (count, n); telem: (count, TELEMETRY);
//            world_out: (count, width(WORLD_OUT, n))
//   q, dq:   the state at tick k0 in, at tick k0 + count out; u_prev: the torque held before
//            tick k0 in (ignored at k0 = 0), the last one out. The controller is reset at 0.
//   done:    [rows written, the tick being computed when an exception stopped the loop (the
//            tick whose row was written last if it came in that tick's RK4 period)]
#include <cmath>
#include <cstdio>

#include "kernel.hpp"

namespace clic {

const Layout WORLD_OUT = {{"q_meas", 'n', Q_MEAS}, {"dq_meas", 'n', DQ_MEAS}, {"u_cmd", 'n', U_CMD},
                          {"f_e_meas", '3', F_E_MEAS}, {"f_e", '3', F_E},
                          {"p_frame", '3', P_FRAME}, {"v_frame", '3', V_FRAME}};
const Layout OUT = {{"q", 'n', OUT_Q}, {"dq", 'n', OUT_DQ}, {"ddq", 'n', OUT_DDQ}};
const Layout DESIRED = {{"q_d", 'n', Q_D}, {"dq_d", 'n', DQ_D}, {"ddq_d", 'n', DDQ_D}};
const Layout STAGE = {{"start", '3', STAGE_START}, {"middle", '3', STAGE_MIDDLE},
                      {"end", '3', STAGE_END}};
const Layout NOISE = {{"q", 'n', NOISE_Q}, {"dq", 'n', NOISE_DQ}, {"f", '3', NOISE_F}};
const Layout WALL = {{"point", '3', WALL_POINT}, {"normal", '3', WALL_NORMAL}, {"k", '1', WALL_K},
                     {"d", '1', WALL_D}, {"exponent", '1', WALL_EXPONENT}, {"mu", '1', WALL_MU},
                     {"v_slip", '1', WALL_V_SLIP}, {"law", '1', WALL_LAW}};
const std::vector<const char*> WALL_LAWS = {"kelvin_voigt", "hunt_crossley"};

// the ring's slot holding what was pushed `slots - 1` pushes ago (a delay of slots - 1 ticks),
// or the first push while fewer have come
static int oldest(long pushed, int slots) { return pushed > slots ? (int)(pushed % slots) : 0; }

World::World(std::shared_ptr<const Model> plant_model, WorldSettings settings)
    : s(std::move(settings)), sensor(std::move(plant_model)),
      wall_at(offsets(WALL, sensor.n)), noise_at(offsets(NOISE, sensor.n)) {
  const int n = sensor.n;
  auto bad = [](const std::string& what) { throw std::invalid_argument("kernel world: " + what); };
  if (s.K.rows() != 3 || s.K.cols() != 3 || s.D.rows() != 3 || s.D.cols() != 3)
    bad("K and D are 3x3");
  if (s.walls.rows() > 0 && s.walls.cols() != width(WALL, n))
    bad("a wall has " + std::to_string(width(WALL, n)) + " numbers (WALL)");
  for (Index w = 0; w < s.walls.rows(); ++w) {
    const double law = s.walls(w, wall_at[WALL_LAW]);
    if (!(law >= 0 && law < (double)WALL_LAWS.size() && law == std::floor(law)))
      bad("a wall's law is an index into WALL_LAWS");
  }
  if (s.res.size() != n) bad("res has n entries");
  if ((s.limit.size() && s.limit.size() != n) || (s.rate.size() && s.rate.size() != n) ||
      (s.coulomb.size() && s.coulomb.size() != n))
    bad("limits and Coulomb levels have n entries");
  if (s.delay_m < 0 || s.delay_u < 0 || !(s.v_c > 0)) bad("delays >= 0 and v_c > 0");
  linear = s.K.cwiseAbs().maxCoeff() > 0 || s.D.cwiseAbs().maxCoeff() > 0;
  ring_q.setZero(n, s.delay_m + 1);
  ring_dq.setZero(n, s.delay_m + 1);
  ring_tau.setZero(n, s.delay_m + 1);
  ring_f.setZero(3, s.delay_m + 1);
  ring_u.setZero(n, s.delay_u + 1);
}

// clic.world.environments: f = c(t) - K p - D v + the walls' forces (Wall.contact_force)
Eigen::Vector3d World::force(const Eigen::Vector3d& c, const Eigen::Vector3d& p,
                             const Eigen::Vector3d& v) const {
  Eigen::Vector3d f = c;
  if (linear) f -= s.K * p + s.D * v;
  for (Index w = 0; w < s.walls.rows(); ++w) {
    const auto r = s.walls.row(w);
    const auto& at = wall_at;
    const Eigen::Vector3d p0 = r.segment<3>(at[WALL_POINT]).transpose(),
                          nrm = r.segment<3>(at[WALL_NORMAL]).transpose();
    const double delta = (p0 - p).dot(nrm);
    if (delta <= 0.0) continue;
    const double rate = -v.dot(nrm), k = r[at[WALL_K]], d = r[at[WALL_D]],
                 e = r[at[WALL_EXPONENT]], mu = r[at[WALL_MU]], vs = r[at[WALL_V_SLIP]];
    double fn;
    if (r[at[WALL_LAW]] == 0.0) {  // WALL_LAWS[0]: kelvin_voigt
      fn = k * delta + d * rate;
    } else {
      const double de = std::pow(delta, e);
      fn = k * de + d * de * rate;
    }
    if (!std::isnan(fn)) fn = std::max(0.0, fn);
    Eigen::Vector3d fw = fn * nrm;
    if (mu > 0.0) {
      const Eigen::Vector3d vt = v - v.dot(nrm) * nrm;
      fw -= mu * fn * vt / std::sqrt(vt.dot(vt) + vs * vs);
    }
    if (!fw.allFinite()) {  // clic.world.wall_overflow, word for word
      char text[320];
      std::snprintf(text, sizeof text,
                    "the wall's force is not finite (stiffness %.3g, penetration %.3g m): it "
                    "overflows double precision; check the wall's stiffness and damping, and "
                    "whether the robot starts inside the wall", k, delta);
      throw NonFiniteError(text);
    }
    f += fw;
  }
  return f;
}

// clic.world.sensors.MeasurementChain.measure, then .delayed
void World::measure(const Vec& q, const Vec& dq, const Eigen::Vector3d& f, const double* noise,
                    double dt, int fid, bool has_force, Vec& qc, Vec& dqc, Vec& tauc,
                    Eigen::Vector3d& fc) {
  const int n = sensor.n;
  const int slots = s.delay_m + 1;
  const int slot = (int)(measured % slots);
  // this tick's readings go straight into the ring's slot (no temporaries per tick)
  auto qm = ring_q.col(slot), dqm = ring_dq.col(slot), taum = ring_tau.col(slot);
  qm = q;
  for (int j = 0; j < n; ++j)
    if (s.res[j] > 0) qm[j] = s.res[j] * std::nearbyint(q[j] / s.res[j]);
  qm += s.q_sigma * Eigen::Map<const Vec>(noise + noise_at[NOISE_Q], n);
  if (s.diff_velocity) {
    if (started)
      v_f = s.a_v * v_f + (1 - s.a_v) * ((qm - q_prev) / dt);
    else
      v_f = dq;
    dqm = v_f;
  } else {
    dqm = dq + s.dq_sigma * Eigen::Map<const Vec>(noise + noise_at[NOISE_DQ], n);
  }
  q_prev = qm;
  const Eigen::Vector3d xf = f + s.bias + s.f_sigma * Eigen::Map<const Eigen::Vector3d>(noise + noise_at[NOISE_F]);
  f_f = started ? Eigen::Vector3d(s.a_f * f_f + (1 - s.a_f) * xf) : xf;
  started = true;
  if (has_force) {
    sensor.frame_jacobian3(q_prev, fid, J3);
    taum.noalias() = J3.transpose() * f_f;
  } else {
    taum.setZero();
  }
  ring_f.col(slot) = f_f;
  ++measured;
  const int old = oldest(measured, slots);
  qc = ring_q.col(old);
  dqc = ring_dq.col(old);
  tauc = ring_tau.col(old);
  fc = ring_f.col(old);
}

// clic.world.drives.ActuatorChain.apply
void World::apply(const Vec& u_cmd, double dt, Vec& u) {
  const int slots = s.delay_u + 1;
  ring_u.col((int)(commanded % slots)) = u_cmd;
  ++commanded;
  u = ring_u.col(oldest(commanded, slots));
  if (s.limit.size()) u = u.cwiseMax(-s.limit).cwiseMin(s.limit);
  if (s.rate.size() && has_applied) {
    const Vec step = s.rate * dt;
    u = applied + (u - applied).cwiseMax(-step).cwiseMin(step);
  }
  applied = u;
  has_applied = true;
}

// clic.world.plant.Plant.coulomb_torque
void World::coulomb_torque(const Vec& dq, Vec& out) const {
  if (!s.coulomb.size()) {
    out.setZero(dq.size());
    return;
  }
  out = -s.coulomb.cwiseProduct((dq / s.v_c).array().tanh().matrix());
}

void simulate(Robot& P, Clic& C, World& W, const ChunkIO& io) {
  Section whole(Profile::LOOP);
  using MapVec = Eigen::Map<const Vec>;
  using V3 = Eigen::Vector3d;
  const int n = P.n, tw = width(TELEMETRY, n, C.p), ww = width(WORLD_OUT, n), nw = width(NOISE, n);
  const std::vector<int> wat = offsets(WORLD_OUT, n), oat = offsets(OUT, n),
                         dat = offsets(DESIRED, n), sat = offsets(STAGE, n);
  const int ow = width(OUT, n), dw = width(DESIRED, n), sw = width(STAGE, n);
  const double h = io.dt / io.substeps;
  const bool env = io.f_tick != nullptr;
  io.done[0] = 0;
  io.done[1] = io.k0;
  if (env) P.M.check_frame(io.fid);
  Vec q = MapVec(io.q, n), dq = MapVec(io.dq, n), u, u_cmd, u_prev = MapVec(io.u_prev, n), ddq,
      a1, tau_e(n), tau_s(n), tau_c(n), qd, dqd, ddqd, qc, dqc, tauc, coul(n), base;
  Vec q2, v2, q3, v3, q4, v4, k1a, k2a, k3a, k4a, tau1, tau2;  // sized once, not per tick
  V3 p = V3::Zero(), v = V3::Zero(), f = V3::Zero(), fc = V3::Zero();
  Mat J3;
  // tau = J(qq)^T f_e(c, p, v) at the state (qq, vv), the world's time part c; zero without one
  auto tau_at = [&](const Vec& qq, const Vec& vv, const double* c, Vec& out_tau) {
    Section s(Profile::WORLD);
    if (!env) {
      out_tau.setZero(n);
      return;
    }
    P.frame_jacobian3(qq, io.fid, J3);
    p = P.data.oMf[io.fid].translation();
    v.noalias() = J3 * vv;
    f = W.force(Eigen::Map<const V3>(c), p, v);
    out_tau.noalias() = J3.transpose() * f;
  };
  // the plant's input besides u: tau_e and the Coulomb friction at the stage's state
  auto stage = [&](const Vec& qq, const Vec& vv, const double* c, Vec& extra) {
    tau_at(qq, vv, c, extra);
    Section s(Profile::WORLD);
    W.coulomb_torque(vv, coul);
    extra += coul;
  };
  for (int i = 0; i < io.count; ++i) {
    const int k = io.k0 + i;
    const double t = k * io.dt;
    io.done[1] = k;
    tau_at(q, dq, env ? io.f_tick + 3L * i : nullptr, tau_e);
    if (!env) p.setZero(), v.setZero(), f.setZero();
    const double* d = io.desired + (long)dw * i;
    qd = MapVec(d + dat[Q_D], n);
    dqd = MapVec(d + dat[DQ_D], n);
    ddqd = MapVec(d + dat[DDQ_D], n);
    if (io.noise) {
      Section s(Profile::WORLD);
      W.measure(q, dq, f, io.noise + (long)nw * i, io.dt, io.fid, env, qc, dqc, tauc, fc);
    } else {
      qc = q, dqc = dq, tauc = tau_e, fc = f;
    }
    if (k == 0) C.reset(qc, dqc, tauc, qd, dqd, ddqd);
    C.step(t, qc, dqc, tauc, qd, dqd, ddqd, u_cmd);
    if (!u_cmd.allFinite()) throw SimulationError("non-finite or misshaped torque " + vec_str(u_cmd));
    {
      Section s(Profile::WORLD);
      W.apply(u_cmd, io.dt, u);
      W.coulomb_torque(dq, coul);
    }
    C.applied(u);  // what acted, for a CLIC that learns from it
    // the logged acceleration (previous torque still held) and RK4's first stage share M, h
    tau_c = tau_e + coul;
    {
      Section s(Profile::PLANT);
      tau1 = (k == 0 ? u : u_prev) + tau_c;
      tau2 = u + tau_c;
      P.forward_dynamics2(q, dq, tau1, tau2, ddq, a1);
    }
    u_prev = u;
    double* o = io.out + (long)ow * i;
    Eigen::Map<Vec>(o + oat[OUT_Q], n) = q;
    Eigen::Map<Vec>(o + oat[OUT_DQ], n) = dq;
    Eigen::Map<Vec>(o + oat[OUT_DDQ], n) = ddq;
    Eigen::Map<Vec>(io.u_out + (long)n * i, n) = u;
    Eigen::Map<Vec>(io.tau_out + (long)n * i, n) = tau_e;
    double* wo = io.world_out + (long)ww * i;
    Eigen::Map<Vec>(wo + wat[Q_MEAS], n) = qc;
    Eigen::Map<Vec>(wo + wat[DQ_MEAS], n) = dqc;
    Eigen::Map<Vec>(wo + wat[U_CMD], n) = u_cmd;
    Eigen::Map<V3>(wo + wat[F_E_MEAS]) = fc;
    Eigen::Map<V3>(wo + wat[F_E]) = f;
    Eigen::Map<V3>(wo + wat[P_FRAME]) = p;
    Eigen::Map<V3>(wo + wat[V_FRAME]) = v;
    C.telemetry(io.telem + (long)tw * i);
    io.done[0] = i + 1;
    ++profile().ticks;
    if (k == io.ticks - 1) break;
    Section plant(Profile::PLANT);
    for (int j = 0; j < io.substeps; ++j) {  // Simulator._rk4
      const double* fs = env ? io.f_stage + (long)sw * (io.substeps * (long)i + j) : nullptr;
      if (j == 0) {
        k1a = a1;
      } else {
        stage(q, dq, fs ? fs + sat[STAGE_START] : nullptr, tau_s);
        tau1 = u + tau_s;
        P.forward_dynamics(q, dq, tau1, k1a);
      }
      q2 = q + 0.5 * h * dq;
      v2 = dq + 0.5 * h * k1a;
      stage(q2, v2, fs ? fs + sat[STAGE_MIDDLE] : nullptr, tau_s);
      tau1 = u + tau_s;
      P.forward_dynamics(q2, v2, tau1, k2a);
      q3 = q + 0.5 * h * v2;
      v3 = dq + 0.5 * h * k2a;
      stage(q3, v3, fs ? fs + sat[STAGE_MIDDLE] : nullptr, tau_s);
      tau1 = u + tau_s;
      P.forward_dynamics(q3, v3, tau1, k3a);
      q4 = q + h * v3;
      v4 = dq + h * k3a;
      stage(q4, v4, fs ? fs + sat[STAGE_END] : nullptr, tau_s);
      tau1 = u + tau_s;
      P.forward_dynamics(q4, v4, tau1, k4a);
      q += h / 6 * (dq + 2 * v2 + 2 * v3 + v4);
      dq += h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a);
    }
    if (!(q.allFinite() && dq.allFinite()))
      throw SimulationError("the state diverged (q=" + vec_str(q) + ")");
  }
  Eigen::Map<Vec>(io.q, n) = q;
  Eigen::Map<Vec>(io.dq, n) = dq;
  Eigen::Map<Vec>(io.u_prev, n) = u_prev;
}

}  // namespace clic
