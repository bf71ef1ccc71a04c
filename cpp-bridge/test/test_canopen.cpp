// Frame-level tests of the bridge's CANopen encoding and decoding, against
// byte layouts from CiA 301 / CiA 402 written out by hand.
#include <cstring>

#include "canopen.hpp"
#include "check.hpp"
#include "units.hpp"

using namespace tt::canopen;

static Frame frame(uint16_t id, std::initializer_list<uint8_t> b) {
  Frame f;
  f.id = id;
  for (uint8_t x : b) f.data[f.len++] = x;
  return f;
}

int main() {
  // NMT: COB-ID 0, [command, node].
  CHECK(nmt(NmtCommand::kResetCommunication, 3) == frame(0x000, {0x82, 0x03}));
  CHECK(nmt(NmtCommand::kStart, 0) == frame(0x000, {0x01, 0x00}));
  CHECK(nmt(NmtCommand::kStop, 4) == frame(0x000, {0x02, 0x04}));
  CHECK(sync() == frame(0x080, {}));
  CHECK(heartbeat(127, NmtState::kOperational) == frame(0x77F, {0x05}));

  // SDO requests: upload 0x40; expedited download 0x2F/0x2B/0x27/0x23 for
  // 1/2/3/4 bytes, index little-endian.
  CHECK(sdo_upload(1, 0x1018, 1) == frame(0x601, {0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0}));
  CHECK(sdo_download(2, 0x6060, 0, 3, 1) == frame(0x602, {0x2F, 0x60, 0x60, 0x00, 3, 0, 0, 0}));
  CHECK(sdo_download(2, 0x1017, 0, 50, 2) == frame(0x602, {0x2B, 0x17, 0x10, 0x00, 50, 0, 0, 0}));
  CHECK(sdo_download(2, 0x1016, 1, 0x007F0096, 4) ==
        frame(0x602, {0x23, 0x16, 0x10, 0x01, 0x96, 0x00, 0x7F, 0x00}));
  // Bytes beyond the size are not sent.
  CHECK(sdo_download(1, 0x6060, 0, 0x1234, 1).data[5] == 0);

  // SDO responses.
  auto up = parse_sdo_response(frame(0x581, {0x43, 0x18, 0x10, 0x01, 0xFB, 0, 0, 0}), 1);
  CHECK(up && up->kind == SdoResponse::Kind::kUploaded && up->index == 0x1018 && up->sub == 1 &&
        up->value == 0xFB && up->len == 4);
  auto up2 = parse_sdo_response(frame(0x581, {0x4B, 0x41, 0x60, 0x00, 0x37, 0x01, 0xAA, 0xBB}), 1);
  CHECK(up2 && up2->len == 2 && up2->value == 0x0137);  // unused bytes masked
  auto dn = parse_sdo_response(frame(0x582, {0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0}), 2);
  CHECK(dn && dn->kind == SdoResponse::Kind::kDownloaded && dn->index == 0x6060);
  auto ab = parse_sdo_response(frame(0x582, {0x80, 0x00, 0x20, 0x00, 0x00, 0x00, 0x02, 0x06}), 2);
  CHECK(ab && ab->kind == SdoResponse::Kind::kAborted && ab->value == 0x06020000);
  CHECK(std::strcmp(abort_text(0x06020000), "object does not exist in the object dictionary") == 0);
  CHECK(!parse_sdo_response(frame(0x583, {0x60, 0, 0, 0, 0, 0, 0, 0}), 2));  // other node
  CHECK(!parse_sdo_response(frame(0x582, {0x60, 0, 0}), 2));                 // short

  // RPDO1: controlword, then target velocity, little-endian, signed.
  CHECK(rpdo1(1, 0x000F, 776) == frame(0x201, {0x0F, 0x00, 0x08, 0x03, 0x00, 0x00}));
  CHECK(rpdo1(2, 0x000F, -776) == frame(0x202, {0x0F, 0x00, 0xF8, 0xFC, 0xFF, 0xFF}));

  // TPDO1 and TPDO2.
  auto t1 = parse_tpdo1(frame(0x183, {0x37, 0x04, 0xF8, 0xFC, 0xFF, 0xFF, 0x2C, 0x01}));
  CHECK(t1 && t1->statusword == 0x0437 && t1->velocity_rpm == -776 && t1->current_ma == 300);
  CHECK(!parse_tpdo1(frame(0x183, {0x37, 0x04})));
  auto t2 = parse_tpdo2(frame(0x284, {0x00, 0x00, 0x00, 0x80}));
  CHECK(t2 && *t2 == INT32_MIN);

  // EMCY and heartbeat.
  auto e = parse_emcy(frame(0x082, {0x10, 0x23, 0x03, 0, 0, 0, 0, 0}));
  CHECK(e && e->code == 0x2310 && e->error_register == 0x03);
  CHECK(std::strcmp(emcy_text(0x2310), "over current") == 0);
  CHECK(std::strcmp(emcy_text(0x8130), "CAN heartbeat error (life guard)") == 0);
  CHECK(!parse_emcy(frame(0x080, {})));  // that is SYNC
  auto hb = parse_heartbeat(frame(0x701, {0x00}));
  CHECK(hb && *hb == NmtState::kBootUp);
  CHECK(parse_heartbeat(frame(0x702, {0x85})) == NmtState::kOperational);  // toggle bit ignored
  CHECK(!parse_heartbeat(frame(0x702, {0x33})));

  // Statusword decoding (EPOS2 values, with extra bits set).
  CHECK(decode_statusword(0x0140) == DriveState::kSwitchOnDisabled);
  CHECK(decode_statusword(0x0121) == DriveState::kReadyToSwitchOn);
  CHECK(decode_statusword(0x0123) == DriveState::kSwitchedOn);
  CHECK(decode_statusword(0x0537) == DriveState::kOperationEnabled);
  CHECK(decode_statusword(0x0117) == DriveState::kQuickStopActive);
  CHECK(decode_statusword(0x011F) == DriveState::kFaultReactionActive);
  CHECK(decode_statusword(0x0108) == DriveState::kFault);
  CHECK(decode_statusword(0x0000) == DriveState::kNotReady);

  // Frame sizes on the wire: an empty frame is 47 bits, 8 bytes 111.
  CHECK(frame_bits(0).nominal == 47 && frame_bits(8).nominal == 111);
  CHECK(frame_bits(8).worst == 111 + 24);

  // Units: 0.13 m/s on a 0.16 m wheel with a 100:1 gear is 776 motor rpm,
  // mirrored on the right; the maximum clamps.
  tt::Config c;
  bool cl = true;
  CHECK(tt::wheel_to_rpm(c, 0, 0.13, &cl) == 776 && !cl);
  CHECK(tt::wheel_to_rpm(c, 1, 0.13, &cl) == -776);
  CHECK(tt::wheel_to_rpm(c, 0, 5.0, &cl) == tt::wheel_to_rpm(c, 0, c.max_velocity_mps, nullptr) &&
        cl);
  CHECK(tt::rpm_to_wheel(c, 1, -776) > 0.1299 && tt::rpm_to_wheel(c, 1, -776) < 0.1301);

  if (g_failures == 0) std::printf("test_canopen: all checks passed\n");
  return g_failures;
}
