// The sampled-data loop of clic.sim.Simulator.run for a CLIC controller, by chunks of ticks
// (clic.native.loop drives it: progress, Ctrl-C and bounded memory between chunks).
//   desired: (count, 3n) q_d, dq_d, ddq_d
//   f_tick:  (count, 3) f_e at every tick; f_stage: (count, substeps, 3, 3) f_e at the RK4
//            stage times t + j h + {0, h/2, h}, exactly as the Python loop evaluates them;
//            both null: no force
//   limit:   (n) torque limit or null
//   out:     (count, 3n) q, dq, ddq; u_out, tau_out: (count, n); telem: (count, TELEMETRY)
//   q, dq:   the state at tick k0 in, at tick k0 + count out; u_prev: the torque held before
//            tick k0 in (ignored at k0 = 0), the last one out. The controller is reset at 0.
//   done:    [rows written, the tick being computed when an exception stopped the loop (the
//            tick whose row was written last if it came in that tick's RK4 period)]
#include "kernel.hpp"

namespace clic {

void simulate(Robot& P, Clic& C, const ChunkIO& io) {
  using MapVec = Eigen::Map<const Vec>;
  const int n = P.n, tw = telemetry_width(n, C.p);
  const double h = io.dt / io.substeps;
  io.done[0] = 0;
  io.done[1] = io.k0;
  if (io.f_tick) P.M.check_frame(io.fid);
  Vec q = MapVec(io.q, n), dq = MapVec(io.dq, n), u, u_prev = MapVec(io.u_prev, n), ddq, a1,
      tau_e(n), tau_s(n), qd, dqd, ddqd;
  Vec q2, v2, q3, v3, q4, v4, k1a, k2a, k3a, k4a;
  Mat J3;
  // tau_e = J(q)^T f at the force frame (zero without a force)
  auto tau_at = [&](const Vec& qq, const double* f, Vec& out_tau) {
    if (!io.f_tick) {
      out_tau.setZero(n);
      return;
    }
    P.frame_jacobian3(qq, io.fid, J3);
    out_tau.noalias() = J3.transpose() * Eigen::Map<const Eigen::Vector3d>(f);
  };
  for (int i = 0; i < io.count; ++i) {
    const int k = io.k0 + i;
    const double t = k * io.dt;
    io.done[1] = k;
    tau_at(q, io.f_tick ? io.f_tick + 3L * i : nullptr, tau_e);
    const double* d = io.desired + 3L * n * i;
    qd = MapVec(d, n);
    dqd = MapVec(d + n, n);
    ddqd = MapVec(d + 2 * n, n);
    if (k == 0) C.reset(q, dq, tau_e, qd, dqd, ddqd);
    C.step(t, q, dq, tau_e, qd, dqd, ddqd, u);
    if (!u.allFinite()) throw SimulationError("non-finite or misshaped torque " + vec_str(u));
    if (io.limit) u = u.cwiseMax(-MapVec(io.limit, n)).cwiseMin(MapVec(io.limit, n));
    // the logged acceleration (previous torque still held) and RK4's first stage share M, h
    P.forward_dynamics2(q, dq, (k == 0 ? u : u_prev) + tau_e, u + tau_e, ddq, a1);
    u_prev = u;
    Eigen::Map<Vec>(io.out + 3L * n * i, n) = q;
    Eigen::Map<Vec>(io.out + 3L * n * i + n, n) = dq;
    Eigen::Map<Vec>(io.out + 3L * n * i + 2 * n, n) = ddq;
    Eigen::Map<Vec>(io.u_out + (long)n * i, n) = u;
    Eigen::Map<Vec>(io.tau_out + (long)n * i, n) = tau_e;
    C.telemetry(io.telem + (long)tw * i);
    io.done[0] = i + 1;
    if (k == io.ticks - 1) break;
    for (int j = 0; j < io.substeps; ++j) {  // Simulator._rk4
      const double* fs = io.f_stage ? io.f_stage + 9L * (io.substeps * (long)i + j) : nullptr;
      if (j == 0) {
        k1a = a1;
      } else {
        tau_at(q, fs, tau_s);
        P.forward_dynamics(q, dq, u + tau_s, k1a);
      }
      q2 = q + 0.5 * h * dq;
      v2 = dq + 0.5 * h * k1a;
      tau_at(q2, fs ? fs + 3 : nullptr, tau_s);
      P.forward_dynamics(q2, v2, u + tau_s, k2a);
      q3 = q + 0.5 * h * v2;
      v3 = dq + 0.5 * h * k2a;
      tau_at(q3, fs ? fs + 3 : nullptr, tau_s);
      P.forward_dynamics(q3, v3, u + tau_s, k3a);
      q4 = q + h * v3;
      v4 = dq + h * k3a;
      tau_at(q4, fs ? fs + 6 : nullptr, tau_s);
      P.forward_dynamics(q4, v4, u + tau_s, k4a);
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
