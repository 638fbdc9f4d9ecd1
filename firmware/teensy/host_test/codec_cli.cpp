// Host-side harness of frame_codec (g++): one command per stdin line, one answer per line.
//   decode <hex>                 -> canonical text of the frame (or "error <code>")
//   encode <TYPE> <seq> <fields> -> hex of the wire bytes (trailing 00 included)
//   split <hex>                  -> each block the splitter finds, decoded, one per line, then "end"
// Used by tests/firmware/test_codec_cross.py against rg_common.teensy_protocol.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <string>
#include <vector>
#include <sstream>
#include <iostream>
#include "../roller_board/frame_codec.h"

using namespace rgl;

static std::vector<uint8_t> from_hex(const std::string& h) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < h.size(); i += 2) out.push_back((uint8_t)strtol(h.substr(i, 2).c_str(), nullptr, 16));
  return out;
}
static std::string to_hex(const uint8_t* b, size_t n) {
  std::string s; char t[3];
  for (size_t i = 0; i < n; ++i) { snprintf(t, 3, "%02x", b[i]); s += t; }
  return s;
}
static std::string floats(const float* f) {
  std::string s; char t[32];
  for (int i = 0; i < N_CHANNELS; ++i) { snprintf(t, 32, "%s%.9g", i ? "," : "", (double)f[i]); s += t; }
  return s;
}
static void read_floats(std::istringstream& in, float* f) { for (int i = 0; i < N_CHANNELS; ++i) in >> f[i]; }

static std::string describe(const uint8_t* wire, size_t n) {
  uint8_t buf[MAX_FRAME_BYTES];
  Frame f;
  ErrorCode e = decode_frame(wire, n, buf, &f);
  char t[256];
  if (e != E_OK) { snprintf(t, sizeof t, "error %d", (int)e); return t; }
  switch (f.type) {
    case HELLO: { Hello m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "HELLO seq=%u version=%u watchdog_ms=%u", f.seq, m.version, m.watchdog_ms); return t; }
    case HELLO_ACK: { HelloAck m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "HELLO_ACK seq=%u version=%u fw_major=%u fw_minor=%u n_channels=%u watchdog_ms=%u", f.seq,
               m.version, m.fw_major, m.fw_minor, m.n_channels, m.watchdog_ms); return t; }
    case TARGETS: { Targets m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "TARGETS seq=%u flags=%u position=", f.seq, m.flags); return t + floats(m.position); }
    case GAINS: { Gains m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "GAINS seq=%u kp=", f.seq);
      return t + floats(m.kp) + " kd=" + floats(m.kd) + " effort_limit=" + floats(m.effort_limit); }
    case HEARTBEAT: { if (f.body_len) return "error 4"; snprintf(t, sizeof t, "HEARTBEAT seq=%u", f.seq); return t; }
    case STATE: { State m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "STATE seq=%u ack_seq=%u device_time_us=%u status=%u rx_errors=%u position=", f.seq, m.ack_seq,
               m.device_time_us, m.status, m.rx_errors);
      return t + floats(m.position) + " velocity=" + floats(m.velocity) + " effort=" + floats(m.effort) + " target=" + floats(m.target); }
    case ERROR: { Error m; if (!unpack(f, &m)) return "error 4";
      snprintf(t, sizeof t, "ERROR seq=%u code=%u bad_crc=%u bad_cobs=%u unknown_type=%u bad_length=%u out_of_order=%u", f.seq,
               m.code, m.bad_crc, m.bad_cobs, m.unknown_type, m.bad_length, m.out_of_order); return t; }
    default: return "error 3";
  }
}

int main() {
  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream in(line);
    std::string cmd; in >> cmd;
    if (cmd == "decode") {
      std::string h; in >> h; std::vector<uint8_t> w = from_hex(h);
      std::cout << describe(w.data(), w.size()) << "\n";
    } else if (cmd == "split") {
      std::string h; in >> h; std::vector<uint8_t> w = from_hex(h);
      FrameSplitter sp;
      for (uint8_t b : w) if (sp.push(b)) std::cout << (sp.overflowed() ? std::string("error 4") : describe(sp.block(), sp.length())) << "\n";
      std::cout << "end\n";
    } else if (cmd == "encode") {
      std::string type; unsigned seq; in >> type >> seq;
      uint8_t body[MAX_FRAME_BYTES], wire[MAX_WIRE_BYTES]; size_t n = 0; uint8_t t = 0;
      if (type == "HELLO") { Hello m; unsigned v, w; in >> v >> w; m.version = v; m.watchdog_ms = w; n = pack(m, body); t = HELLO; }
      else if (type == "HELLO_ACK") { HelloAck m; unsigned a, b, c, d, e; in >> a >> b >> c >> d >> e;
        m.version = a; m.fw_major = b; m.fw_minor = c; m.n_channels = d; m.watchdog_ms = e; n = pack(m, body); t = HELLO_ACK; }
      else if (type == "TARGETS") { Targets m; unsigned fl; in >> fl; m.flags = fl; read_floats(in, m.position); n = pack(m, body); t = TARGETS; }
      else if (type == "GAINS") { Gains m; read_floats(in, m.kp); read_floats(in, m.kd); read_floats(in, m.effort_limit); n = pack(m, body); t = GAINS; }
      else if (type == "HEARTBEAT") { n = 0; t = HEARTBEAT; }
      else if (type == "STATE") { State m; unsigned a, d, s, e; in >> a >> d >> s >> e; m.ack_seq = a; m.device_time_us = d; m.status = s; m.rx_errors = e;
        read_floats(in, m.position); read_floats(in, m.velocity); read_floats(in, m.effort); read_floats(in, m.target); n = pack(m, body); t = STATE; }
      else if (type == "ERROR") { Error m; unsigned a, b, c, d, e, f; in >> a >> b >> c >> d >> e >> f;
        m.code = a; m.bad_crc = b; m.bad_cobs = c; m.unknown_type = d; m.bad_length = e; m.out_of_order = f; n = pack(m, body); t = ERROR; }
      else { std::cout << "unknown type\n"; continue; }
      size_t w = encode_frame(t, (uint16_t)seq, body, n, wire);
      std::cout << to_hex(wire, w) << "\n";
    } else if (cmd == "seq_newer") {
      unsigned a, b; in >> a >> b; std::cout << (seq_newer((uint16_t)a, (uint16_t)b) ? "1" : "0") << "\n";
    } else {
      std::cout << "unknown command\n";
    }
    std::cout.flush();
  }
  return 0;
}
