// Teensy roller-board link: COBS framing, CRC-16/CCITT-FALSE, message pack/unpack.
// Portable C++11 (no Arduino headers): compiled into the firmware and, on the host, into
// tests/firmware/codec_cli (g++) to cross-check against rg_common.teensy_protocol.
// Specification: services/hand_io/PROTOCOL.md.
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace rgl {

const uint8_t PROTOCOL_VERSION = 1;
const int N_CHANNELS = 8;
const size_t MAX_FRAME_BYTES = 250;              // decoded: type + seq + body + crc
const size_t MAX_WIRE_BYTES = MAX_FRAME_BYTES + MAX_FRAME_BYTES / 254 + 2;  // COBS + 0x00

enum MsgType : uint8_t {
  HELLO = 0x01, TARGETS = 0x02, GAINS = 0x03, HEARTBEAT = 0x04,
  HELLO_ACK = 0x81, STATE = 0x82, ERROR = 0x83,
};
enum Status : uint16_t {
  ST_WATCHDOG = 0x0001, ST_HOLD = 0x0002, ST_NOT_CONFIGURED = 0x0004,
  ST_FAULT = 0x0008, ST_LIMIT = 0x0010, ST_BAD_FRAME = 0x0020,
};
enum ErrorCode : uint8_t {
  E_OK = 0, E_BAD_CRC = 1, E_BAD_COBS = 2, E_UNKNOWN_TYPE = 3, E_BAD_LENGTH = 4,
  E_OUT_OF_ORDER = 5, E_VERSION = 6,
};
const uint8_t TARGETS_FLAG_HOLD = 0x01;

uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc = 0xFFFF);
// returns bytes written (no trailing zero); out must hold n + n/254 + 1
size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out);
// returns bytes written, or 0 with *err set (E_BAD_COBS)
size_t cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t out_cap, ErrorCode* err);

struct Frame {
  uint8_t type;
  uint16_t seq;
  const uint8_t* body;   // points into the decode buffer
  size_t body_len;
};
// wire (without the 0x00) -> frame; buf holds the decoded bytes (MAX_FRAME_BYTES)
ErrorCode decode_frame(const uint8_t* wire, size_t n, uint8_t* buf, Frame* out);
// -> bytes on the wire including the trailing 0x00; out must hold MAX_WIRE_BYTES
size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_len, uint8_t* out);
bool seq_newer(uint16_t seq, uint16_t last);

struct Hello { uint8_t version; uint16_t watchdog_ms; };
struct HelloAck { uint8_t version, fw_major, fw_minor, n_channels; uint16_t watchdog_ms; };
struct Targets { uint8_t flags; float position[N_CHANNELS]; };
struct Gains { float kp[N_CHANNELS], kd[N_CHANNELS], effort_limit[N_CHANNELS]; };
struct State {
  uint16_t ack_seq; uint32_t device_time_us; uint16_t status, rx_errors;
  float position[N_CHANNELS], velocity[N_CHANNELS], effort[N_CHANNELS], target[N_CHANNELS];
};
struct Error { uint8_t code; uint16_t bad_crc, bad_cobs, unknown_type, bad_length, out_of_order; };

// body packers (return body length) and unpackers (false: wrong length)
size_t pack(const Hello& m, uint8_t* b);
size_t pack(const HelloAck& m, uint8_t* b);
size_t pack(const Targets& m, uint8_t* b);
size_t pack(const Gains& m, uint8_t* b);
size_t pack(const State& m, uint8_t* b);
size_t pack(const Error& m, uint8_t* b);
bool unpack(const Frame& f, Hello* m);
bool unpack(const Frame& f, HelloAck* m);
bool unpack(const Frame& f, Targets* m);
bool unpack(const Frame& f, Gains* m);
bool unpack(const Frame& f, State* m);
bool unpack(const Frame& f, Error* m);

// Splits a byte stream at 0x00; push() returns true when a complete block is ready in block()
class FrameSplitter {
 public:
  bool push(uint8_t byte);
  const uint8_t* block() const { return buf_; }
  size_t length() const { return len_; }
  bool overflowed() const { return overflowed_; }
 private:
  uint8_t buf_[MAX_WIRE_BYTES];
  size_t len_ = 0, fill_ = 0;
  bool overflowed_ = false, dropping_ = false;
};

}  // namespace rgl
