#include "coulomb_friction.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace mpic::sim {

CoulombFriction::CoulombFriction(const mjModel* m, double slip_speed) : vs_(slip_speed), nbody_(m->nbody) {
  if (!(slip_speed > 0.0) || !std::isfinite(slip_speed))
    throw std::invalid_argument("slip_speed=" + std::to_string(slip_speed) + ": must be > 0 [m/s]");
  const int ng = m->ngeom;
  env_.resize(ng);
  prio_.resize(ng);
  body_.resize(ng);
  fric_.resize(ng);
  for (int g = 0; g < ng; ++g) {
    env_[g] = m->geom_contype[g] == 0 && m->geom_conaffinity[g] != 0;
    prio_[g] = m->geom_priority[g];
    body_[g] = m->geom_bodyid[g];
    fric_[g] = m->geom_friction[3 * g];
  }
  root_.assign(m->body_rootid, m->body_rootid + nbody_);
  prev_.assign(nbody_, {});
  next_.assign(nbody_, {});
  in_prev_.assign(nbody_, 0);
  in_next_.assign(nbody_, 0);
  prev_list_.reserve(nbody_);
  next_list_.reserve(nbody_);
}

void CoulombFriction::reset(mjData* d) noexcept {
  for (int b : prev_list_) {
    for (int j = 0; j < 6; ++j) d->xfrc_applied[6 * b + j] -= prev_[b][j];
    in_prev_[b] = 0;
  }
  prev_list_.clear();
  total_ = {0.0, 0.0, 0.0};
}

void CoulombFriction::apply(const mjModel*, mjData* d) noexcept {
  const int ncon = d->ncon;
  if (ncon == 0 && prev_list_.empty()) return;
  next_list_.clear();
  double total[3] = {0.0, 0.0, 0.0};
  const double vs2 = vs_ * vs_;
  for (int i = 0; i < ncon; ++i) {
    const mjContact& c = d->contact[i];
    const int g1 = c.geom[0], g2 = c.geom[1];
    if (g1 < 0 || g2 < 0) continue;  // flex contacts
    const bool e1 = env_[g1];
    if (c.dim != 1 || e1 == static_cast<bool>(env_[g2]) || c.efc_address < 0) continue;
    const double fn = d->efc_force[c.efc_address];
    if (!(fn > 0.0)) continue;
    // MuJoCo's pair rule: the higher-priority geom's friction, else the larger one
    const int p1 = prio_[g1], p2 = prio_[g2];
    const double mu = p1 != p2 ? (p1 > p2 ? fric_[g1] : fric_[g2]) : std::max(fric_[g1], fric_[g2]);
    if (mu <= 0.0) continue;
    const int b = e1 ? body_[g2] : body_[g1];
    const double nx = c.frame[0], ny = c.frame[1], nz = c.frame[2];
    const double px = c.pos[0], py = c.pos[1], pz = c.pos[2];
    // the body's velocity at the contact point from cvel ([w; v] at its tree's subtree com)
    const double* cv = d->cvel + 6 * b;
    const double wx = cv[0], wy = cv[1], wz = cv[2];
    double vx = cv[3], vy = cv[4], vz = cv[5];
    const double* o = d->subtree_com + 3 * root_[b];
    const double rx = px - o[0], ry = py - o[1], rz = pz - o[2];
    vx += wy * rz - wz * ry;  // v + w × r
    vy += wz * rx - wx * rz;
    vz += wx * ry - wy * rx;
    const double vn = vx * nx + vy * ny + vz * nz;
    const double tx = vx - vn * nx, ty = vy - vn * ny, tz = vz - vn * nz;
    const double k = -mu * fn / std::pow(tx * tx + ty * ty + tz * tz + vs2, 0.5);
    const double fx = k * tx, fy = k * ty, fz = k * tz;
    const double* ci = d->xipos + 3 * b;  // xfrc_applied acts at the body's com
    const double qx = px - ci[0], qy = py - ci[1], qz = pz - ci[2];
    if (!in_next_[b]) {
      in_next_[b] = 1;
      next_[b] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
      next_list_.push_back(b);  // capacity nbody: no allocation
    }
    auto& w = next_[b];
    w[0] += fx;
    w[1] += fy;
    w[2] += fz;
    w[3] += qy * fz - qz * fy;
    w[4] += qz * fx - qx * fz;
    w[5] += qx * fy - qy * fx;
    total[0] += fx;
    total[1] += fy;
    total[2] += fz;
  }
  double* xfrc = d->xfrc_applied;  // replace the previous friction wrenches
  for (int b : next_list_) {
    double* x = xfrc + 6 * b;
    if (in_prev_[b]) {
      for (int j = 0; j < 6; ++j) x[j] += next_[b][j] - prev_[b][j];
    } else {
      for (int j = 0; j < 6; ++j) x[j] += next_[b][j];
    }
  }
  for (int b : prev_list_) {
    if (!in_next_[b]) {
      double* x = xfrc + 6 * b;
      for (int j = 0; j < 6; ++j) x[j] -= prev_[b][j];
    }
    in_prev_[b] = 0;
  }
  for (int b : next_list_) {
    prev_[b] = next_[b];
    in_prev_[b] = 1;
    in_next_[b] = 0;
  }
  prev_list_.swap(next_list_);
  total_ = {total[0], total[1], total[2]};
}

}  // namespace mpic::sim
