#include "board.h"
#include <math.h>

namespace rgl {

Board::Board() {
  for (int i = 0; i < N_CHANNELS; ++i) {
    target_[i] = position_[i] = velocity_[i] = effort_[i] = 0.0f;
    kp_[i] = 2.0f; kd_[i] = 0.02f; effort_limit_[i] = 0.8f;
    limits_[i].lower = -INFINITY; limits_[i].upper = INFINITY;
  }
}

uint16_t Board::status() const {
  uint16_t s = 0;
  if (watchdog_tripped_) s |= ST_WATCHDOG;
  if (hold_) s |= ST_HOLD;
  if (!configured_) s |= ST_NOT_CONFIGURED;
  if (fault_) s |= ST_FAULT;
  if (limit_hit_) s |= ST_LIMIT;
  if (bad_frame_seen_) s |= ST_BAD_FRAME;
  return s;
}

void Board::hold_here() { for (int i = 0; i < N_CHANNELS; ++i) target_[i] = position_[i]; }

size_t Board::reply_state(uint16_t ack, uint32_t now_us, uint8_t* out) {
  State m;
  m.ack_seq = ack; m.device_time_us = now_us; m.status = status(); m.rx_errors = (uint16_t)rx_errors();
  for (int i = 0; i < N_CHANNELS; ++i) {
    m.position[i] = position_[i]; m.velocity[i] = velocity_[i]; m.effort[i] = effort_[i]; m.target[i] = target_[i];
  }
  uint8_t body[MAX_FRAME_BYTES];
  bad_frame_seen_ = false;
  limit_hit_ = false;
  return encode_frame(STATE, tx_seq_++, body, pack(m, body), out);
}

size_t Board::reply_error(ErrorCode code, uint8_t* out) {
  switch (code) {
    case E_BAD_CRC: ++bad_crc_; break;
    case E_BAD_COBS: ++bad_cobs_; break;
    case E_UNKNOWN_TYPE: ++unknown_type_; break;
    case E_OUT_OF_ORDER: ++out_of_order_; break;
    default: ++bad_length_; break;
  }
  bad_frame_seen_ = true;
  Error m = {(uint8_t)code, bad_crc_, bad_cobs_, unknown_type_, bad_length_, out_of_order_};
  uint8_t body[16];
  return encode_frame(ERROR, tx_seq_++, body, pack(m, body), out);
}

size_t Board::on_overflow(uint8_t* out) { return reply_error(E_BAD_LENGTH, out); }

size_t Board::on_block(const uint8_t* wire, size_t n, uint32_t now_us, uint8_t* out) {
  uint8_t buf[MAX_FRAME_BYTES];
  Frame f;
  ErrorCode e = decode_frame(wire, n, buf, &f);
  if (e != E_OK) return reply_error(e, out);
  if (f.type == HELLO) {
    Hello h;
    if (!unpack(f, &h)) return reply_error(E_BAD_LENGTH, out);
    if (h.version != PROTOCOL_VERSION) return reply_error(E_VERSION, out);
    configured_ = true; have_seq_ = true; last_seq_ = f.seq; last_rx_us_ = now_us;
    watchdog_ms_ = h.watchdog_ms ? h.watchdog_ms : DEFAULT_WATCHDOG_MS;
    watchdog_tripped_ = false; hold_ = false;
    hold_here();  // a new session starts from where the motors are
    HelloAck a = {PROTOCOL_VERSION, FW_MAJOR, FW_MINOR, (uint8_t)N_CHANNELS, watchdog_ms_};
    uint8_t body[16];
    return encode_frame(HELLO_ACK, tx_seq_++, body, pack(a, body), out);
  }
  if (f.type != TARGETS && f.type != GAINS && f.type != HEARTBEAT) return reply_error(E_UNKNOWN_TYPE, out);
  if (!configured_) return reply_state(f.seq, now_us, out);  // NOT_CONFIGURED in status; nothing applied
  if (have_seq_ && !seq_newer(f.seq, last_seq_)) return reply_error(E_OUT_OF_ORDER, out);
  if (f.type == TARGETS) {
    Targets t;
    if (!unpack(f, &t)) return reply_error(E_BAD_LENGTH, out);
    bool finite = true;
    for (int i = 0; i < N_CHANNELS; ++i) finite = finite && isfinite(t.position[i]);
    if (!finite) return reply_error(E_BAD_LENGTH, out);
    bool hold = (t.flags & TARGETS_FLAG_HOLD) != 0;
    if (hold && !hold_) hold_here();
    hold_ = hold;
    if (!hold_) {
      for (int i = 0; i < N_CHANNELS; ++i) {
        float v = t.position[i];
        if (v < limits_[i].lower) { v = limits_[i].lower; limit_hit_ = true; }
        if (v > limits_[i].upper) { v = limits_[i].upper; limit_hit_ = true; }
        target_[i] = v;
      }
    }
  } else if (f.type == GAINS) {
    Gains g;
    if (!unpack(f, &g)) return reply_error(E_BAD_LENGTH, out);
    for (int i = 0; i < N_CHANNELS; ++i) {
      if (!(g.kp[i] >= 0 && g.kd[i] >= 0 && g.effort_limit[i] >= 0 && g.effort_limit[i] <= 1)) return reply_error(E_BAD_LENGTH, out);
    }
    for (int i = 0; i < N_CHANNELS; ++i) { kp_[i] = g.kp[i]; kd_[i] = g.kd[i]; effort_limit_[i] = g.effort_limit[i]; }
  } else {
    if (f.body_len != 0) return reply_error(E_BAD_LENGTH, out);
  }
  have_seq_ = true; last_seq_ = f.seq; last_rx_us_ = now_us;
  if (watchdog_tripped_) { watchdog_tripped_ = false; }
  return reply_state(f.seq, now_us, out);
}

void Board::control(const float* position, const float* velocity, uint32_t now_us, float* effort_out) {
  for (int i = 0; i < N_CHANNELS; ++i) { position_[i] = position[i]; velocity_[i] = velocity[i]; }
  if (configured_ && !watchdog_tripped_ && (uint32_t)(now_us - last_rx_us_) > (uint32_t)watchdog_ms_ * 1000u) {
    watchdog_tripped_ = true;
    hold_here();  // stop where we are; the next valid host frame re-arms
  }
  for (int i = 0; i < N_CHANNELS; ++i) {
    float u = 0.0f;
    if (configured_ && !fault_) u = kp_[i] * (target_[i] - position_[i]) - kd_[i] * velocity_[i];
    if (u > effort_limit_[i]) u = effort_limit_[i];
    if (u < -effort_limit_[i]) u = -effort_limit_[i];
    effort_[i] = effort_out[i] = u;
  }
}

}  // namespace rgl
