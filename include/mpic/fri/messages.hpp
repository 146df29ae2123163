// KUKA Sunrise FRI (Fast Robot Interface) messages as fixed-size structs.
//
// Written from the published interface facts of the protocol (field numbers, types, labels,
// array caps and enum values); no code of the vendor's client SDK is used. Every array has its
// wire cap, so decoding and encoding allocate nothing. "has_*" flags are the proto2 presence of
// optional fields. Versions: 1.x (1.14-1.16 schema), 2.5 (2.x schema, unframed), 2.7 (2.x schema
// plus a length/CRC-32 frame).
#pragma once

#include <cstddef>
#include <cstdint>

namespace mpic {
namespace fri {

constexpr int kJoints = 7;                        ///< LBR joints; every joint array carries exactly 7
constexpr std::uint32_t kMonitorMessageId = 0x245142;   ///< robot -> client (LBR monitoring)
constexpr std::uint32_t kCommandMessageId = 0x34001;    ///< client -> robot (LBR command)
constexpr std::size_t kMaxDatagram = 1500;        ///< the client's receive and encode buffer size
constexpr int kMaxName = 63;                      ///< string fields: at most 63 bytes (char[64])
constexpr int kMaxTransformations = 5;
constexpr int kMaxIO = 10;

/// The protocol version on the wire (schema + framing).
enum class Version : std::uint8_t { k1x = 1, k25 = 25, k27 = 27 };
inline bool schema2(Version v) noexcept { return v != Version::k1x; }

enum SessionState : std::int32_t { IDLE = 0, MONITORING_WAIT = 1, MONITORING_READY = 2, COMMANDING_WAIT = 3,
                                   COMMANDING_ACTIVE = 4 };
enum ConnectionQuality : std::int32_t { POOR = 0, FAIR = 1, GOOD = 2, EXCELLENT = 3 };
enum SafetyState : std::int32_t { NORMAL_OPERATION = 0, SAFETY_STOP_LEVEL_0 = 1, SAFETY_STOP_LEVEL_1 = 2,
                                  SAFETY_STOP_LEVEL_2 = 3 };
enum OperationMode : std::int32_t { TEST_MODE_1 = 0, TEST_MODE_2 = 1, AUTOMATIC_MODE = 2 };
enum DriveState : std::int32_t { OFF = 0, TRANSITIONING = 1, ACTIVE = 2 };
enum ControlMode : std::int32_t { POSITION_CONTROLMODE = 0, CARTESIAN_IMPEDANCE_CONTROLMODE = 1,
                                  JOINT_IMPEDANCE_CONTROLMODE = 2, NO_CONTROLMODE = 3 };
enum ClientCommandMode : std::int32_t { NO_COMMAND_MODE = 0, JOINT_POSITION = 1, WRENCH = 2, TORQUE = 3,
                                        CARTESIAN_POSE = 4 };
enum OverlayType : std::int32_t { NO_OVERLAY = 0, JOINT = 1, CARTESIAN = 2 };

struct Header {
  std::uint32_t message_identifier = 0;          // 1 req
  std::uint32_t sequence_counter = 0;            // 2 req
  std::uint32_t reflected_sequence_counter = 0;  // 3 req
};

/// JointValues (field 1 'value', repeated double; unpacked on encode, packed or unpacked on decode).
struct JointValues {
  bool has = false;
  double value[kJoints] = {0, 0, 0, 0, 0, 0, 0};
};

struct TimeStamp {
  bool has = false;
  std::uint32_t sec = 0;      // 1 req
  std::uint32_t nanosec = 0;  // 2 req
};

/// CartesianVector (field 1 'element', repeated double, packed, <= 6).
struct CartesianVector {
  bool has = false;
  int count = 0;
  double element[6] = {0, 0, 0, 0, 0, 0};
};

/// Transformation (1.x: name, matrix <= 12) or QuaternionTransformation (2.x: name, element <= 7);
/// the same field numbers, the cap depends on the schema.
struct Transformation {
  bool has = false;
  char name[kMaxName + 1] = {0};  // 1 req
  int count = 0;                  // 2 rep packed
  double value[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  TimeStamp timestamp;            // 3 opt
};

struct RedundancyInformation {  // 2.x
  bool has = false;
  std::int32_t strategy = 0;  // 1 req (E1 = 0, NONE = 4)
  double value = 0;           // 2 req
};

struct IOValue {  // >= 1.14
  char name[kMaxName + 1] = {0};  // 1 req
  std::int32_t type = 0;          // 2 req
  std::int32_t direction = 0;     // 3 req
  bool has_digital_value = false;
  std::uint64_t digital_value = 0;  // 4 opt
  bool has_analog_value = false;
  double analog_value = 0;          // 5 opt
};

struct MessageEndOf {  // 1.x, 2.5 (field 15)
  bool has = false;
  bool has_message_length = false;
  std::int32_t message_length = 0;  // 1 opt
  bool has_checksum = false;        // 2 opt (Checksum)
  bool has_crc32 = false;
  std::int32_t crc32 = 0;           // Checksum.1 opt
};

struct RobotInfo {
  bool has = false;
  bool has_number_of_joints = false;
  std::int32_t number_of_joints = 0;  // 1
  bool has_safety_state = false;
  std::int32_t safety_state = 0;      // 2
  int drive_state_count = 0;          // 5 rep (packed or unpacked on decode; packed on encode)
  std::int32_t drive_state[kJoints] = {0, 0, 0, 0, 0, 0, 0};
  bool has_operation_mode = false;
  std::int32_t operation_mode = 0;    // 6
  bool has_control_mode = false;
  std::int32_t control_mode = 0;      // 7
};

struct MonitorData {
  bool has = false;
  JointValues measured_joint_position;   // 1
  JointValues measured_torque;           // 2
  JointValues commanded_joint_position;  // 3 (1.x only)
  JointValues commanded_torque;          // 4
  JointValues external_torque;           // 5
  CartesianVector external_force;        // 6 (2.7 only)
  int read_io_count = 0;                 // 8 (<= 10)
  IOValue read_io[kMaxIO];
  Transformation measured_cartesian_pose;             // 9 (2.x)
  RedundancyInformation measured_redundancy_information;  // 10 (2.x)
  TimeStamp timestamp;                   // 15
};

struct ConnectionInfo {
  bool has = false;
  std::int32_t session_state = 0;  // 1 req
  std::int32_t quality = 0;        // 2 req
  bool has_send_period = false;
  std::uint32_t send_period = 0;   // 3 opt [ms]
  bool has_receive_multiplier = false;
  std::uint32_t receive_multiplier = 0;  // 4 opt
};

struct IpoData {
  bool has = false;
  JointValues joint_position;                   // 1
  Transformation cartesian_pose;                // 2 (2.x)
  RedundancyInformation redundancy_information; // 3 (2.x)
  bool has_client_command_mode = false;
  std::int32_t client_command_mode = 0;         // 10
  bool has_overlay_type = false;
  std::int32_t overlay_type = 0;                // 11
  bool has_tracking_performance = false;
  double tracking_performance = 0;              // 12
};

/// FRIMonitoringMessage (robot -> client).
struct MonitoringMessage {
  Header header;                 // 1 req
  RobotInfo robot_info;          // 2
  MonitorData monitor_data;      // 3
  ConnectionInfo connection_info;  // 4
  IpoData ipo_data;              // 5
  int requested_transformation_count = 0;  // 6 (<= 5)
  Transformation requested_transformations[kMaxTransformations];
  MessageEndOf end_of_message_data;  // 15 (1.x, 2.5)
};

struct CommandData {
  bool has = false;
  JointValues joint_position;                     // 1
  CartesianVector cartesian_wrench_feed_forward;  // 2
  JointValues joint_torque;                       // 3
  int commanded_transformation_count = 0;         // 4 (<= 5)
  Transformation commanded_transformations[kMaxTransformations];
  int write_io_count = 0;                         // 5 (<= 10)
  IOValue write_io[kMaxIO];
  Transformation cartesian_pose;                  // 6 (2.x)
  RedundancyInformation redundancy_information;   // 7 (2.x)
};

/// FRICommandMessage (client -> robot).
struct CommandMessage {
  Header header;                     // 1 req
  CommandData command_data;          // 2
  MessageEndOf end_of_message_data;  // 15 (1.x, 2.5)
};

}  // namespace fri
}  // namespace mpic
