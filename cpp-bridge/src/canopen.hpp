// CANopen (CiA 301 / CiA 402) frames as the bridge exchanges them with the
// EPOS2: NMT, SYNC, heartbeat, EMCY, expedited SDO and the PDO layouts the
// bridge maps. Pure encoding and decoding; no I/O, no allocation.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

namespace tt::canopen {

/// One classic CAN frame with an 11-bit identifier.
struct Frame {
  uint16_t id = 0;
  uint8_t len = 0;
  std::array<uint8_t, 8> data{};

  bool operator==(const Frame& o) const { return id == o.id && len == o.len && data == o.data; }
};

/// COB-ID function codes of the predefined connection set.
namespace cob {
constexpr uint16_t kNmt = 0x000;
constexpr uint16_t kSync = 0x080;
constexpr uint16_t kEmcy = 0x080;
constexpr uint16_t kTpdo1 = 0x180;
constexpr uint16_t kRpdo1 = 0x200;
constexpr uint16_t kTpdo2 = 0x280;
constexpr uint16_t kSdoTx = 0x580;  // server to client
constexpr uint16_t kSdoRx = 0x600;  // client to server
constexpr uint16_t kHeartbeat = 0x700;
}  // namespace cob

enum class NmtCommand : uint8_t {
  kStart = 0x01,
  kStop = 0x02,
  kPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};

enum class NmtState : uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};

/// CiA 402 drive states. The values are drive_status_t's STATE_* constants.
enum class DriveState : int8_t {
  kUnknown = 0,
  kNotReady = 1,
  kSwitchOnDisabled = 2,
  kReadyToSwitchOn = 3,
  kSwitchedOn = 4,
  kOperationEnabled = 5,
  kQuickStopActive = 6,
  kFaultReactionActive = 7,
  kFault = 8,
};

/// Controlword commands (CiA 402, device control).
namespace controlword {
constexpr uint16_t kShutdown = 0x0006;
constexpr uint16_t kSwitchOn = 0x0007;
constexpr uint16_t kEnableOperation = 0x000F;
constexpr uint16_t kDisableVoltage = 0x0000;
constexpr uint16_t kQuickStop = 0x0002;
constexpr uint16_t kFaultReset = 0x0080;
}  // namespace controlword

/// Frame builders.
Frame nmt(NmtCommand c, uint8_t node);
Frame sync();
Frame heartbeat(uint8_t node, NmtState s);
/// Expedited SDO upload (read) request.
Frame sdo_upload(uint8_t node, uint16_t index, uint8_t sub);
/// Expedited SDO download (write) request of `len` bytes (1..4).
Frame sdo_download(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t len);
/// RPDO1 as the bridge maps it: controlword (16 bit) + target velocity
/// 0x60FF (32 bit, rpm).
Frame rpdo1(uint8_t node, uint16_t controlword, int32_t target_rpm);

/// An SDO server response.
struct SdoResponse {
  enum class Kind { kUploaded, kDownloaded, kAborted, kOther } kind = Kind::kOther;
  uint16_t index = 0;
  uint8_t sub = 0;
  /// The value read (kUploaded) or the abort code (kAborted).
  uint32_t value = 0;
  /// Bytes read (kUploaded; 4 when the size is not indicated).
  uint8_t len = 0;
};
/// Decode a frame on 0x580 + node; nullopt for any other frame.
std::optional<SdoResponse> parse_sdo_response(const Frame& f, uint8_t node);

/// TPDO1 as the bridge maps it: statusword, velocity actual 0x606C (rpm),
/// current actual 0x6078 (mA).
struct Tpdo1 {
  uint16_t statusword = 0;
  int32_t velocity_rpm = 0;
  int16_t current_ma = 0;
};
std::optional<Tpdo1> parse_tpdo1(const Frame& f);
/// TPDO2: position actual 0x6064 (quadcounts).
std::optional<int32_t> parse_tpdo2(const Frame& f);

/// An EMCY message.
struct Emcy {
  uint16_t code = 0;
  uint8_t error_register = 0;
};
std::optional<Emcy> parse_emcy(const Frame& f);

/// A heartbeat or boot-up: the node's NMT state byte.
std::optional<NmtState> parse_heartbeat(const Frame& f);

/// The CiA 402 state a statusword shows.
DriveState decode_statusword(uint16_t sw);

/// Human-readable texts (static strings).
const char* state_name(DriveState s);
const char* abort_text(uint32_t code);
/// EPOS2 device error codes (firmware specification, "Device errors") and
/// the generic CiA 301 classes for the rest.
const char* emcy_text(uint16_t code);

/// Bits on the wire for a classic frame with an 11-bit identifier and `len`
/// data bytes: 47 + 8 len without stuffing, plus the worst-case stuff bits
/// (one per 4 bits of the 34 + 8 len stuffed bits after the first).
struct FrameBits {
  int nominal;
  int worst;
};
FrameBits frame_bits(int len);

}  // namespace tt::canopen
