// g++ test of the board logic: bad frames never move a motor, out-of-order frames are dropped,
// the command watchdog holds, HOLD freezes targets. Exit code 0 = pass.
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "../roller_board/board.h"

using namespace rgl;
static int failures = 0;
#define CHECK(c) do { if (!(c)) { printf("FAIL %s:%d %s\n", __FILE__, __LINE__, #c); ++failures; } } while (0)

static size_t frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t n, uint8_t* wire) {
  size_t w = encode_frame(type, seq, body, n, wire);
  return w - 1;  // without the 0x00
}
static uint8_t reply_type(const uint8_t* out, size_t n) {
  uint8_t buf[MAX_FRAME_BYTES]; Frame f;
  return decode_frame(out, n - 1, buf, &f) == E_OK ? f.type : 0;
}

int main() {
  Board b;
  uint8_t wire[MAX_WIRE_BYTES], out[MAX_WIRE_BYTES], body[MAX_FRAME_BYTES];
  float pos[N_CHANNELS] = {0}, vel[N_CHANNELS] = {0}, eff[N_CHANNELS];
  uint32_t t = 1000;
  Targets tg; tg.flags = 0; for (int i = 0; i < N_CHANNELS; ++i) tg.position[i] = 0.5f;
  // before HELLO: targets refused
  size_t n = frame(TARGETS, 1, body, pack(tg, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == STATE);
  CHECK(b.target()[0] == 0.0f && (b.status() & ST_NOT_CONFIGURED));
  Hello h = {PROTOCOL_VERSION, 100};
  n = frame(HELLO, 2, body, pack(h, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == HELLO_ACK);
  n = frame(TARGETS, 3, body, pack(tg, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == STATE);
  CHECK(b.target()[0] == 0.5f);
  // bad CRC: counted, ERROR reply, targets unchanged
  tg.position[0] = 2.0f;
  n = frame(TARGETS, 4, body, pack(tg, body), wire);
  wire[5] ^= 0x10;
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == ERROR);
  CHECK(b.target()[0] == 0.5f && b.rx_errors() == 1);
  // truncated
  n = frame(TARGETS, 5, body, pack(tg, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n - 7, t, out)) == ERROR);
  CHECK(b.target()[0] == 0.5f);
  // unknown type
  n = frame(0x55, 6, body, 0, wire);
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == ERROR);
  // out of order (seq 3 again)
  n = frame(TARGETS, 3, body, pack(tg, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n, t, out)) == ERROR);
  CHECK(b.target()[0] == 0.5f && b.rx_errors() == 4);
  // a good one moves
  n = frame(TARGETS, 7, body, pack(tg, body), wire);
  b.on_block(wire, n, t, out);
  CHECK(b.target()[0] == 2.0f);
  // PD output bounded
  b.control(pos, vel, t, eff);
  CHECK(eff[0] > 0 && eff[0] <= 0.8f + 1e-6f);
  // watchdog: 150 ms of silence -> hold where the motors are
  pos[0] = 1.25f;
  b.control(pos, vel, t + 150000, eff);
  CHECK((b.status() & ST_WATCHDOG) && b.target()[0] == 1.25f);
  // HOLD flag freezes targets
  n = frame(TARGETS, 8, body, pack(tg, body), wire);
  b.on_block(wire, n, t + 151000, out);
  CHECK(b.target()[0] == 2.0f && !(b.status() & ST_WATCHDOG));
  tg.flags = TARGETS_FLAG_HOLD; tg.position[0] = -3.0f;
  n = frame(TARGETS, 9, body, pack(tg, body), wire);
  b.on_block(wire, n, t + 152000, out);
  CHECK(b.target()[0] == 1.25f && (b.status() & ST_HOLD));
  // limits clip
  b.set_limits(0, -1.0f, 1.0f);
  tg.flags = 0; tg.position[0] = 5.0f;
  n = frame(TARGETS, 10, body, pack(tg, body), wire);
  b.on_block(wire, n, t + 153000, out);
  CHECK(b.target()[0] == 1.0f);
  // NaN target refused
  tg.position[0] = NAN;
  n = frame(TARGETS, 11, body, pack(tg, body), wire);
  CHECK(reply_type(out, b.on_block(wire, n, t + 154000, out)) == ERROR && b.target()[0] == 1.0f);
  printf(failures ? "board_test: %d failures\n" : "board_test: ok\n", failures);
  return failures ? 1 : 0;
}
