#include "frame_codec.h"
#include <string.h>

namespace rgl {

uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc) {
  for (size_t i = 0; i < n; ++i) {
    crc ^= (uint16_t)data[i] << 8;
    for (int k = 0; k < 8; ++k) crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
  }
  return crc;
}

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  size_t code_at = 0, w = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code; code_at = w++; code = 1;
    } else {
      out[w++] = in[i];
      if (++code == 0xFF) { out[code_at] = code; code_at = w++; code = 1; }
    }
  }
  out[code_at] = code;
  return w;
}

size_t cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t out_cap, ErrorCode* err) {
  size_t i = 0, w = 0;
  *err = E_OK;
  while (i < n) {
    uint8_t code = in[i++];
    if (code == 0 || i + code - 1 > n) { *err = E_BAD_COBS; return 0; }
    for (uint8_t k = 1; k < code; ++k) {
      uint8_t b = in[i++];
      if (b == 0 || w >= out_cap) { *err = b == 0 ? E_BAD_COBS : E_BAD_LENGTH; return 0; }
      out[w++] = b;
    }
    if (code != 0xFF && i < n) {
      if (w >= out_cap) { *err = E_BAD_LENGTH; return 0; }
      out[w++] = 0;
    }
  }
  return w;
}

ErrorCode decode_frame(const uint8_t* wire, size_t n, uint8_t* buf, Frame* out) {
  ErrorCode err;
  size_t len = cobs_decode(wire, n, buf, MAX_FRAME_BYTES, &err);
  if (err != E_OK) return err;
  if (len < 5) return E_BAD_LENGTH;
  uint16_t crc = (uint16_t)buf[len - 2] | ((uint16_t)buf[len - 1] << 8);
  if (crc16(buf, len - 2) != crc) return E_BAD_CRC;
  out->type = buf[0];
  out->seq = (uint16_t)buf[1] | ((uint16_t)buf[2] << 8);
  out->body = buf + 3;
  out->body_len = len - 5;
  return E_OK;
}

size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_len, uint8_t* out) {
  uint8_t raw[MAX_FRAME_BYTES];
  if (body_len + 5 > MAX_FRAME_BYTES) return 0;
  raw[0] = type; raw[1] = (uint8_t)(seq & 0xFF); raw[2] = (uint8_t)(seq >> 8);
  memcpy(raw + 3, body, body_len);
  uint16_t crc = crc16(raw, body_len + 3);
  raw[body_len + 3] = (uint8_t)(crc & 0xFF); raw[body_len + 4] = (uint8_t)(crc >> 8);
  size_t w = cobs_encode(raw, body_len + 5, out);
  out[w++] = 0;
  return w;
}

bool seq_newer(uint16_t seq, uint16_t last) {
  uint16_t d = (uint16_t)(seq - last);
  return d != 0 && d < 0x8000;
}

// ---------------------------------------------------------------- little-endian helpers
static uint8_t* put_u16(uint8_t* b, uint16_t v) { b[0] = v & 0xFF; b[1] = v >> 8; return b + 2; }
static uint8_t* put_u32(uint8_t* b, uint32_t v) { for (int i = 0; i < 4; ++i) b[i] = (v >> (8 * i)) & 0xFF; return b + 4; }
static uint8_t* put_f32(uint8_t* b, float f) { uint32_t v; memcpy(&v, &f, 4); return put_u32(b, v); }
static uint8_t* put_f8(uint8_t* b, const float* f) { for (int i = 0; i < N_CHANNELS; ++i) b = put_f32(b, f[i]); return b; }
static uint16_t get_u16(const uint8_t* b) { return (uint16_t)b[0] | ((uint16_t)b[1] << 8); }
static uint32_t get_u32(const uint8_t* b) { uint32_t v = 0; for (int i = 0; i < 4; ++i) v |= (uint32_t)b[i] << (8 * i); return v; }
static float get_f32(const uint8_t* b) { uint32_t v = get_u32(b); float f; memcpy(&f, &v, 4); return f; }
static const uint8_t* get_f8(const uint8_t* b, float* f) { for (int i = 0; i < N_CHANNELS; ++i, b += 4) f[i] = get_f32(b); return b; }

size_t pack(const Hello& m, uint8_t* b) { b[0] = m.version; put_u16(b + 1, m.watchdog_ms); return 3; }
size_t pack(const HelloAck& m, uint8_t* b) {
  b[0] = m.version; b[1] = m.fw_major; b[2] = m.fw_minor; b[3] = m.n_channels; put_u16(b + 4, m.watchdog_ms); return 6;
}
size_t pack(const Targets& m, uint8_t* b) { b[0] = m.flags; put_f8(b + 1, m.position); return 1 + 4 * N_CHANNELS; }
size_t pack(const Gains& m, uint8_t* b) {
  uint8_t* p = put_f8(b, m.kp); p = put_f8(p, m.kd); p = put_f8(p, m.effort_limit); return (size_t)(p - b);
}
size_t pack(const State& m, uint8_t* b) {
  uint8_t* p = put_u16(b, m.ack_seq); p = put_u32(p, m.device_time_us); p = put_u16(p, m.status); p = put_u16(p, m.rx_errors);
  p = put_f8(p, m.position); p = put_f8(p, m.velocity); p = put_f8(p, m.effort); p = put_f8(p, m.target);
  return (size_t)(p - b);
}
size_t pack(const Error& m, uint8_t* b) {
  b[0] = m.code; uint8_t* p = put_u16(b + 1, m.bad_crc); p = put_u16(p, m.bad_cobs); p = put_u16(p, m.unknown_type);
  p = put_u16(p, m.bad_length); p = put_u16(p, m.out_of_order); return (size_t)(p - b);
}

bool unpack(const Frame& f, Hello* m) {
  if (f.type != HELLO || f.body_len != 3) return false;
  m->version = f.body[0]; m->watchdog_ms = get_u16(f.body + 1); return true;
}
bool unpack(const Frame& f, HelloAck* m) {
  if (f.type != HELLO_ACK || f.body_len != 6) return false;
  m->version = f.body[0]; m->fw_major = f.body[1]; m->fw_minor = f.body[2]; m->n_channels = f.body[3];
  m->watchdog_ms = get_u16(f.body + 4); return true;
}
bool unpack(const Frame& f, Targets* m) {
  if (f.type != TARGETS || f.body_len != 1 + 4 * N_CHANNELS) return false;
  m->flags = f.body[0]; get_f8(f.body + 1, m->position); return true;
}
bool unpack(const Frame& f, Gains* m) {
  if (f.type != GAINS || f.body_len != 12 * N_CHANNELS) return false;
  const uint8_t* p = get_f8(f.body, m->kp); p = get_f8(p, m->kd); get_f8(p, m->effort_limit); return true;
}
bool unpack(const Frame& f, State* m) {
  if (f.type != STATE || f.body_len != 10 + 16 * N_CHANNELS) return false;
  const uint8_t* p = f.body;
  m->ack_seq = get_u16(p); m->device_time_us = get_u32(p + 2); m->status = get_u16(p + 6); m->rx_errors = get_u16(p + 8);
  p = get_f8(p + 10, m->position); p = get_f8(p, m->velocity); p = get_f8(p, m->effort); get_f8(p, m->target);
  return true;
}
bool unpack(const Frame& f, Error* m) {
  if (f.type != ERROR || f.body_len != 11) return false;
  const uint8_t* p = f.body;
  m->code = p[0]; m->bad_crc = get_u16(p + 1); m->bad_cobs = get_u16(p + 3); m->unknown_type = get_u16(p + 5);
  m->bad_length = get_u16(p + 7); m->out_of_order = get_u16(p + 9); return true;
}

bool FrameSplitter::push(uint8_t byte) {
  if (byte == 0) {
    len_ = fill_; fill_ = 0;
    overflowed_ = dropping_; dropping_ = false;
    return len_ > 0 || overflowed_;
  }
  if (dropping_) return false;
  if (fill_ >= sizeof(buf_)) { dropping_ = true; fill_ = 0; return false; }
  buf_[fill_++] = byte;
  return false;
}

}  // namespace rgl
