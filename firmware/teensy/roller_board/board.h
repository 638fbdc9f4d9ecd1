// Roller-board logic, portable (no Arduino headers): protocol handling, command watchdog,
// PD loops with limits. roller_board.ino supplies the hardware (encoders, PWM, clock);
// host_test/board_test.cpp runs it under g++.
#pragma once
#include "frame_codec.h"

namespace rgl {

const uint8_t FW_MAJOR = 1, FW_MINOR = 0;
const uint16_t DEFAULT_WATCHDOG_MS = 100;

struct ChannelLimits { float lower, upper; };  // rad; rollers: +-inf

class Board {
 public:
  Board();
  void set_limits(int ch, float lower, float upper) { limits_[ch].lower = lower; limits_[ch].upper = upper; }
  // one complete COBS block (without 0x00) from the host; writes at most one reply into out
  size_t on_block(const uint8_t* wire, size_t n, uint32_t now_us, uint8_t* out);
  size_t on_overflow(uint8_t* out);  // a block longer than the buffer
  // one control period: positions/velocities measured, efforts (PWM fraction) returned
  void control(const float* position, const float* velocity, uint32_t now_us, float* effort_out);
  const float* target() const { return target_; }
  uint16_t status() const;
  uint32_t rx_errors() const { return bad_crc_ + bad_cobs_ + unknown_type_ + bad_length_ + out_of_order_; }
  void set_fault(bool f) { fault_ = f; }

 private:
  size_t reply_state(uint16_t ack, uint32_t now_us, uint8_t* out);
  size_t reply_error(ErrorCode code, uint8_t* out);
  void hold_here();

  float target_[N_CHANNELS], kp_[N_CHANNELS], kd_[N_CHANNELS], effort_limit_[N_CHANNELS];
  float position_[N_CHANNELS], velocity_[N_CHANNELS], effort_[N_CHANNELS];
  ChannelLimits limits_[N_CHANNELS];
  bool configured_ = false, have_seq_ = false, hold_ = false, watchdog_tripped_ = false, limit_hit_ = false;
  bool bad_frame_seen_ = false, fault_ = false;
  uint16_t last_seq_ = 0, tx_seq_ = 0, watchdog_ms_ = DEFAULT_WATCHDOG_MS;
  uint32_t last_rx_us_ = 0;
  uint16_t bad_crc_ = 0, bad_cobs_ = 0, unknown_type_ = 0, bad_length_ = 0, out_of_order_ = 0;
};

}  // namespace rgl
