// Roller Grasper V3 roller board: Teensy 3.6, 4 pivot + 4 roller micro DC motors under PD.
// Protocol: services/hand_io/PROTOCOL.md (frames: frame_codec.*, logic: board.*).
// Pins below are this build's wiring; change them to match yours.
#include <Arduino.h>
#include <Encoder.h>   // Teensyduino's quadrature encoder library
#include "board.h"

using namespace rgl;

const uint32_t CONTROL_PERIOD_US = 1000;          // PD at 1 kHz
const float COUNTS_PER_REV[N_CHANNELS] = {        // encoder counts per joint revolution (gearbox included)
  1200.f, 1200.f, 1200.f, 1200.f, 1200.f, 1200.f, 1200.f, 1200.f};
const int PWM_PIN[N_CHANNELS] = {2, 3, 4, 5, 6, 7, 8, 9};
const int DIR_PIN[N_CHANNELS] = {24, 25, 26, 27, 28, 29, 30, 31};
const int FAULT_PIN = 32;                         // driver nFAULT, active low
Encoder enc[N_CHANNELS] = {
  Encoder(33, 34), Encoder(35, 36), Encoder(37, 38), Encoder(39, 14),
  Encoder(15, 16), Encoder(17, 18), Encoder(19, 20), Encoder(21, 22)};
const float PIVOT_LIMIT_RAD = 3.14159265f;

Board board;
FrameSplitter splitter;
uint8_t out[MAX_WIRE_BYTES];
float pos[N_CHANNELS], vel[N_CHANNELS], last_pos[N_CHANNELS], effort[N_CHANNELS];
uint32_t next_control_us;

void setup() {
  Serial.begin(12000000);  // USB serial: the baud is ignored, full speed 12 Mbit/s
  analogWriteResolution(12);
  for (int i = 0; i < N_CHANNELS; ++i) {
    pinMode(DIR_PIN[i], OUTPUT);
    analogWriteFrequency(PWM_PIN[i], 20000);
    analogWrite(PWM_PIN[i], 0);
    last_pos[i] = 0.f;
    if (i % 2 == 0) board.set_limits(i, -PIVOT_LIMIT_RAD, PIVOT_LIMIT_RAD);  // pivots; rollers unbounded
  }
  pinMode(FAULT_PIN, INPUT_PULLUP);
  next_control_us = micros();
}

void loop() {
  while (Serial.available()) {
    if (splitter.push((uint8_t)Serial.read())) {
      size_t n = splitter.overflowed() ? board.on_overflow(out)
                                       : board.on_block(splitter.block(), splitter.length(), micros(), out);
      if (n) Serial.write(out, n);
    }
  }
  uint32_t now = micros();
  if ((int32_t)(now - next_control_us) >= 0) {
    const float dt = CONTROL_PERIOD_US * 1e-6f;
    next_control_us += CONTROL_PERIOD_US;
    for (int i = 0; i < N_CHANNELS; ++i) {
      pos[i] = enc[i].read() * (6.2831853f / COUNTS_PER_REV[i]);
      vel[i] = (pos[i] - last_pos[i]) / dt;
      last_pos[i] = pos[i];
    }
    board.set_fault(digitalRead(FAULT_PIN) == LOW);
    board.control(pos, vel, now, effort);
    for (int i = 0; i < N_CHANNELS; ++i) {
      digitalWrite(DIR_PIN[i], effort[i] >= 0 ? HIGH : LOW);
      analogWrite(PWM_PIN[i], (int)(fabsf(effort[i]) * 4095.f));
    }
  }
}
