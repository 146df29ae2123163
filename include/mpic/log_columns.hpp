// The log's column map: the one table of the task-space columns every log writer fills (the
// compiled simulation tick, the FRI driver tick, and through the binding
// mpic._core.LOG_COLUMN_GROUPS the Python writers: mpic.logs.columns builds COLUMNS and the SimLog
// slices from it).
//
// A log row is the task columns below (kTaskColumns of them, in this order), then the joint
// columns q1..qn, dq1..dqn, tau1..taun, then columns a writer adds by name (flags, ctrl_flags,
// compute_time, ...). To add a task column: add one entry to kGroups (and its id to Group);
// every start index moves with it, the writers index by Group.
#pragma once

namespace mpic::logcols {

/// A group of adjacent columns: key (the Python SimLog attribute), column names, width.
struct ColumnGroup {
  const char* key;
  const char* names[3];
  int width;
};

/// The groups, in column order (ids of kGroups).
enum Group : int {
  kGT, kGP, kGV, kGA, kGU, kGF, kGPRef, kGVRef, kGARef, kGStatus, kGSlack, kGSolveTime, kGO, kGW, kGURot, kGM,
  kGroupCount
};

inline constexpr ColumnGroup kGroups[kGroupCount] = {
    {"T", {"t"}, 1},                                 // time [s]
    {"P", {"p_x", "p_y", "p_z"}, 3},                 // tool-tip position [m]
    {"V", {"v_x", "v_y", "v_z"}, 3},                 // linear velocity [m/s]
    {"A", {"a_x", "a_y", "a_z"}, 3},                 // linear acceleration estimate [m/s^2]
    {"U", {"u_x", "u_y", "u_z"}, 3},                 // commanded acceleration, linear part [m/s^2]
    {"F", {"f_x", "f_y", "f_z"}, 3},                 // wrench, force [N]
    {"PR", {"pr_x", "pr_y", "pr_z"}, 3},             // reference position [m]
    {"VR", {"vr_x", "vr_y", "vr_z"}, 3},             // reference velocity [m/s]
    {"AR", {"ar_x", "ar_y", "ar_z"}, 3},             // reference acceleration [m/s^2]
    {"STATUS", {"status"}, 1},                       // mpic.Status value (braking: the writer's value)
    {"SLACK", {"slack"}, 1},                         // slack of the soft constraints
    {"SOLVE_TIME", {"solve_time"}, 1},               // controller update time [s]
    {"O", {"o_x", "o_y", "o_z"}, 3},                 // orientation error (rotation vector) [rad]
    {"W", {"w_x", "w_y", "w_z"}, 3},                 // angular velocity [rad/s]
    {"UR", {"u_rx", "u_ry", "u_rz"}, 3},             // commanded acceleration, angular part [rad/s^2]
    {"M", {"m_x", "m_y", "m_z"}, 3},                 // wrench, torque [Nm]
};

/// First column of group g.
constexpr int start(int g) noexcept {
  int s = 0;
  for (int i = 0; i < g; ++i) s += kGroups[i].width;
  return s;
}

inline constexpr int kT = start(kGT), kP = start(kGP), kV = start(kGV), kA = start(kGA), kU = start(kGU),
                     kF = start(kGF), kPRef = start(kGPRef), kVRef = start(kGVRef), kARef = start(kGARef),
                     kStatus = start(kGStatus), kSlack = start(kGSlack), kSolveTime = start(kGSolveTime),
                     kO = start(kGO), kW = start(kGW), kURot = start(kGURot), kM = start(kGM);
/// Number of task columns; the joint columns start here.
inline constexpr int kTaskColumns = start(kGroupCount);

}  // namespace mpic::logcols
