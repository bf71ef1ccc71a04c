#include "canopen.hpp"

namespace tt::canopen {
namespace {

Frame make(uint16_t id, std::initializer_list<uint8_t> bytes) {
  Frame f;
  f.id = id;
  for (uint8_t b : bytes) f.data[f.len++] = b;
  return f;
}

uint8_t lo(uint32_t v) {
  return static_cast<uint8_t>(v & 0xFF);
}
uint8_t byte(uint32_t v, int i) {
  return static_cast<uint8_t>((v >> (8 * i)) & 0xFF);
}
uint16_t u16(const Frame& f, int at) {
  return static_cast<uint16_t>(f.data[at] | (f.data[at + 1] << 8));
}
uint32_t u32(const Frame& f, int at) {
  return static_cast<uint32_t>(f.data[at]) | static_cast<uint32_t>(f.data[at + 1]) << 8 |
         static_cast<uint32_t>(f.data[at + 2]) << 16 | static_cast<uint32_t>(f.data[at + 3]) << 24;
}

}  // namespace

Frame nmt(NmtCommand c, uint8_t node) {
  return make(cob::kNmt, {static_cast<uint8_t>(c), node});
}

Frame sync() {
  return make(cob::kSync, {});
}

Frame heartbeat(uint8_t node, NmtState s) {
  return make(static_cast<uint16_t>(cob::kHeartbeat + node), {static_cast<uint8_t>(s)});
}

Frame sdo_upload(uint8_t node, uint16_t index, uint8_t sub) {
  return make(static_cast<uint16_t>(cob::kSdoRx + node),
              {0x40, lo(index), byte(index, 1), sub, 0, 0, 0, 0});
}

Frame sdo_download(uint8_t node, uint16_t index, uint8_t sub, uint32_t value, uint8_t len) {
  if (len < 1) len = 1;
  if (len > 4) len = 4;
  // ccs = 1, e = 1, s = 1, n = 4 - len unused bytes.
  const auto cmd = static_cast<uint8_t>(0x23 | ((4 - len) << 2));
  if (len < 4) value &= (1u << (8 * len)) - 1;
  return make(static_cast<uint16_t>(cob::kSdoRx + node),
              {cmd, lo(index), byte(index, 1), sub, byte(value, 0), byte(value, 1), byte(value, 2),
               byte(value, 3)});
}

Frame rpdo1(uint8_t node, uint16_t cw, int32_t target_rpm) {
  const auto v = static_cast<uint32_t>(target_rpm);
  return make(static_cast<uint16_t>(cob::kRpdo1 + node),
              {lo(cw), byte(cw, 1), byte(v, 0), byte(v, 1), byte(v, 2), byte(v, 3)});
}

std::optional<SdoResponse> parse_sdo_response(const Frame& f, uint8_t node) {
  if (f.id != cob::kSdoTx + node || f.len != 8) return std::nullopt;
  SdoResponse r;
  r.index = u16(f, 1);
  r.sub = f.data[3];
  r.value = u32(f, 4);
  const uint8_t cmd = f.data[0];
  switch (cmd >> 5) {
    case 2:  // initiate upload response (scs = 2)
      if ((cmd & 0x02) == 0) {
        r.kind = SdoResponse::Kind::kOther;  // segmented: not used here
        break;
      }
      r.kind = SdoResponse::Kind::kUploaded;
      r.len = (cmd & 0x01) ? static_cast<uint8_t>(4 - ((cmd >> 2) & 0x03)) : 4;
      if (r.len < 4) r.value &= (1u << (8 * r.len)) - 1;
      break;
    case 3:  // initiate download response
      r.kind = SdoResponse::Kind::kDownloaded;
      r.value = 0;
      break;
    case 4:
      r.kind = SdoResponse::Kind::kAborted;
      break;
    default:
      r.kind = SdoResponse::Kind::kOther;
  }
  return r;
}

std::optional<Tpdo1> parse_tpdo1(const Frame& f) {
  if ((f.id & 0x780) != cob::kTpdo1 || f.len != 8) return std::nullopt;
  Tpdo1 t;
  t.statusword = u16(f, 0);
  t.velocity_rpm = static_cast<int32_t>(u32(f, 2));
  t.current_ma = static_cast<int16_t>(u16(f, 6));
  return t;
}

std::optional<int32_t> parse_tpdo2(const Frame& f) {
  if ((f.id & 0x780) != cob::kTpdo2 || f.len != 4) return std::nullopt;
  return static_cast<int32_t>(u32(f, 0));
}

std::optional<Emcy> parse_emcy(const Frame& f) {
  if ((f.id & 0x780) != cob::kEmcy || (f.id & 0x7F) == 0 || f.len != 8) return std::nullopt;
  return Emcy{u16(f, 0), f.data[2]};
}

std::optional<NmtState> parse_heartbeat(const Frame& f) {
  if ((f.id & 0x780) != cob::kHeartbeat || (f.id & 0x7F) == 0 || f.len != 1) return std::nullopt;
  const uint8_t s = f.data[0] & 0x7F;
  switch (s) {
    case 0x00:
    case 0x04:
    case 0x05:
    case 0x7F:
      return static_cast<NmtState>(s);
    default:
      return std::nullopt;
  }
}

DriveState decode_statusword(uint16_t sw) {
  const int a = sw & 0x4F, b = sw & 0x6F;
  if (a == 0x00) return DriveState::kNotReady;
  if (a == 0x40) return DriveState::kSwitchOnDisabled;
  if (a == 0x0F) return DriveState::kFaultReactionActive;
  if (a == 0x08) return DriveState::kFault;
  if (b == 0x21) return DriveState::kReadyToSwitchOn;
  if (b == 0x23) return DriveState::kSwitchedOn;
  if (b == 0x27) return DriveState::kOperationEnabled;
  if (b == 0x07) return DriveState::kQuickStopActive;
  return DriveState::kUnknown;
}

const char* state_name(DriveState s) {
  switch (s) {
    case DriveState::kUnknown:
      return "unknown";
    case DriveState::kNotReady:
      return "not ready to switch on";
    case DriveState::kSwitchOnDisabled:
      return "switch on disabled";
    case DriveState::kReadyToSwitchOn:
      return "ready to switch on";
    case DriveState::kSwitchedOn:
      return "switched on";
    case DriveState::kOperationEnabled:
      return "operation enabled";
    case DriveState::kQuickStopActive:
      return "quick stop active";
    case DriveState::kFaultReactionActive:
      return "fault reaction active";
    case DriveState::kFault:
      return "fault";
  }
  return "unknown";
}

const char* abort_text(uint32_t code) {
  switch (code) {
    case 0x05030000:
      return "toggle bit not alternated";
    case 0x05040000:
      return "SDO protocol timed out";
    case 0x05040001:
      return "command specifier not valid or unknown";
    case 0x05040005:
      return "out of memory";
    case 0x06010000:
      return "unsupported access to an object";
    case 0x06010001:
      return "attempt to read a write-only object";
    case 0x06010002:
      return "attempt to write a read-only object";
    case 0x06020000:
      return "object does not exist in the object dictionary";
    case 0x06040041:
      return "object cannot be mapped to the PDO";
    case 0x06040042:
      return "number and length of mapped objects exceed the PDO length";
    case 0x06040043:
      return "general parameter incompatibility";
    case 0x06040047:
      return "general internal incompatibility in the device";
    case 0x06060000:
      return "access failed due to a hardware error";
    case 0x06070010:
      return "data type does not match, length of service parameter does not match";
    case 0x06070012:
      return "data type does not match, length too high";
    case 0x06070013:
      return "data type does not match, length too low";
    case 0x06090011:
      return "subindex does not exist";
    case 0x06090030:
      return "value range of parameter exceeded";
    case 0x06090031:
      return "value of parameter written too high";
    case 0x06090032:
      return "value of parameter written too low";
    case 0x08000000:
      return "general error";
    case 0x08000020:
      return "data cannot be transferred or stored";
    case 0x08000021:
      return "data cannot be transferred because of local control";
    case 0x08000022:
      return "data cannot be transferred because of the present device state";
    default:
      return "unknown abort code";
  }
}

const char* emcy_text(uint16_t code) {
  switch (code) {
    case 0x0000:
      return "no error (error reset)";
    case 0x1000:
      return "generic error";
    case 0x2310:
      return "over current";
    case 0x3210:
      return "over voltage";
    case 0x3220:
      return "under voltage";
    case 0x4210:
      return "over temperature";
    case 0x5113:
      return "supply voltage (+5 V) too low";
    case 0x5114:
      return "supply voltage output stage too low";
    case 0x6100:
      return "internal software error";
    case 0x6320:
      return "software parameter error";
    case 0x7320:
      return "position sensor error";
    case 0x8110:
      return "CAN overrun (objects lost)";
    case 0x8111:
      return "CAN overrun";
    case 0x8120:
      return "CAN passive mode";
    case 0x8130:
      return "CAN heartbeat error (life guard)";
    case 0x8150:
      return "CAN transmit COB-ID collision";
    case 0x81FD:
      return "CAN bus off";
    case 0x81FE:
      return "CAN Rx queue overrun";
    case 0x81FF:
      return "CAN Tx queue overrun";
    case 0x8210:
      return "CAN PDO length error";
    case 0x8611:
      return "following error";
    case 0xFF01:
      return "hall sensor error";
    case 0xFF02:
      return "index processing error";
    case 0xFF03:
      return "encoder resolution error";
    case 0xFF04:
      return "hall sensor not found";
    case 0xFF06:
      return "negative limit switch";
    case 0xFF07:
      return "positive limit switch";
    case 0xFF08:
      return "hall angle detection error";
    case 0xFF09:
      return "software position limit";
    case 0xFF0A:
      return "position sensor breach";
    case 0xFF0B:
      return "system overloaded";
    default:
      break;
  }
  switch (code >> 12) {
    case 0x2:
      return "current (unlisted code)";
    case 0x3:
      return "voltage (unlisted code)";
    case 0x4:
      return "temperature (unlisted code)";
    case 0x5:
      return "device hardware (unlisted code)";
    case 0x6:
      return "device software (unlisted code)";
    case 0x8:
      return "monitoring or communication (unlisted code)";
    default:
      return "unlisted error code";
  }
}

FrameBits frame_bits(int len) {
  // SOF 1, ID 11, RTR 1, IDE 1, r0 1, DLC 4, data 8 len, CRC 15: stuffed
  // (34 + 8 len bits). CRC delimiter 1, ACK 2, EOF 7, IFS 3: not stuffed.
  const int stuffed = 34 + 8 * len;
  return FrameBits{stuffed + 13, stuffed + 13 + (stuffed - 1) / 4};
}

}  // namespace tt::canopen
