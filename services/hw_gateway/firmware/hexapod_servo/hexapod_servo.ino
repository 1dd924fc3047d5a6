// hexapod_servo.ino: the Teensy (3.x / 4.x) servo bridge of services/hw_gateway.
// The protocol is defined in services/hw_gateway/servo_link.py; this is its other end.
//
// Frames, little-endian: 0x00 | COBS(version u8 | type u8 | seq u16 | payload | crc u16) | 0x00,
// crc = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over version..payload.
//   host -> Teensy  PULSES 0x01: 18 x u16 pulse width (us), legs 1..6 x (coxa, femur, tibia)
//   host -> Teensy  ARM    0x02: empty
//   Teensy -> host  STATUS 0x81: state u8, seq of the last good frame u16, bad frames u16,
//                                watchdog trips u16; every STATUS_PERIOD_MS
//
// States: DISARMED at boot (no pulses, servo power off). ARM -> ARMED; the outputs come on with
// the first PULSES after it. ARMED and no valid frame for WATCHDOG_MS -> TRIPPED: pulses off and
// servo power cut (digital servos may hold without a signal; only a power cut relaxes them),
// until the next ARM. A frame that fails COBS, CRC, version, type or length is counted, never
// acted on.
//
// Hardware: two PCA9685 boards on I2C (0x40: legs 1-3, 0x41: legs 4-6; servo i of the 18 is
// channel i % 9 of board i / 9), both /OE pins on PIN_OUTPUT_ENABLE, the servo supply switched by
// a relay or MOSFET on PIN_SERVO_POWER. Library: "Adafruit PWM Servo Driver Library".

#include <Adafruit_PWMServoDriver.h>
#include <Wire.h>

const uint8_t VERSION = 1;
const uint8_t TYPE_PULSES = 0x01, TYPE_ARM = 0x02, TYPE_STATUS = 0x81;
const int N_SERVOS = 18;
const int SERVOS_PER_BOARD = 9;
const uint32_t WATCHDOG_MS = 250;
const uint32_t STATUS_PERIOD_MS = 100;
const uint16_t PULSE_MIN_US = 500, PULSE_MAX_US = 2500;  // clamped here again
const float SERVO_FREQ_HZ = 50.0f;
const uint32_t PCA9685_OSC_HZ = 25000000;  // calibrate per board (the chip's is 23-27 MHz)
const uint8_t PIN_OUTPUT_ENABLE = 2;       // PCA9685 /OE: LOW = outputs on
const uint8_t PIN_SERVO_POWER = 3;         // servo supply: HIGH = on
const size_t MAX_ENCODED = 64;             // a PULSES frame is 43 bytes encoded

enum State : uint8_t { DISARMED = 0, ARMED = 1, TRIPPED = 2 };

Adafruit_PWMServoDriver boards[2] = {Adafruit_PWMServoDriver(0x40), Adafruit_PWMServoDriver(0x41)};
State state = DISARMED;
bool outputs_on = false;
float us_per_tick = 0;
uint32_t last_frame_ms = 0, last_status_ms = 0;
uint16_t last_seq = 0, bad_frames = 0, trips = 0, tx_seq = 0;
uint8_t rx[MAX_ENCODED];
size_t rx_len = 0;
bool rx_overflow = false;

uint16_t crc16_ccitt(const uint8_t *data, size_t n) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (int b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1;
  }
  return crc;
}

// COBS-decodes `in` (the bytes between two delimiters, so no zeros); 0 if malformed.
size_t cobs_decode(const uint8_t *in, size_t n, uint8_t *out) {
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = in[i];
    if (code == 0 || i + code > n) return 0;
    for (size_t k = i + 1; k < i + code; k++) out[o++] = in[k];
    i += code;
    if (code < 0xFF && i < n) out[o++] = 0;
  }
  return o;
}

size_t cobs_encode(const uint8_t *in, size_t n, uint8_t *out) {
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; i++) {
    if (in[i]) {
      out[o++] = in[i];
      code++;
    }
    if (!in[i] || code == 0xFF) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    }
  }
  out[code_at] = code;
  return o;
}

uint16_t get_u16(const uint8_t *p) { return p[0] | (uint16_t)p[1] << 8; }

void put_u16(uint8_t *p, uint16_t v) {
  p[0] = v & 0xFF;
  p[1] = v >> 8;
}

void set_outputs(bool on) {
  digitalWrite(PIN_OUTPUT_ENABLE, on ? LOW : HIGH);
  digitalWrite(PIN_SERVO_POWER, on ? HIGH : LOW);
  outputs_on = on;
}

void stop_pulses() {
  set_outputs(false);
  for (int i = 0; i < N_SERVOS; i++) {
    boards[i / SERVOS_PER_BOARD].setPWM(i % SERVOS_PER_BOARD, 0, 4096);  // 4096: fully off
  }
}

void write_pulses(const uint8_t *payload) {
  for (int i = 0; i < N_SERVOS; i++) {
    uint16_t us = constrain(get_u16(payload + 2 * i), PULSE_MIN_US, PULSE_MAX_US);
    uint16_t ticks = (uint16_t)(us / us_per_tick + 0.5f);
    boards[i / SERVOS_PER_BOARD].setPWM(i % SERVOS_PER_BOARD, 0, ticks);
  }
  if (!outputs_on) set_outputs(true);  // the first PULSES after ARM: targets set, then power
}

void handle_frame(const uint8_t *encoded, size_t n) {
  uint8_t raw[MAX_ENCODED];
  size_t len = cobs_decode(encoded, n, raw);
  if (len < 6 || raw[0] != VERSION || crc16_ccitt(raw, len - 2) != get_u16(raw + len - 2)) {
    bad_frames++;
    return;
  }
  uint8_t type = raw[1];
  size_t payload_len = len - 6;
  if (type == TYPE_ARM && payload_len == 0) {
    state = ARMED;
  } else if (type == TYPE_PULSES && payload_len == 2 * N_SERVOS) {
    if (state == ARMED) write_pulses(raw + 4);
  } else {
    bad_frames++;
    return;
  }
  last_seq = get_u16(raw + 2);
  last_frame_ms = millis();
}

void read_serial() {
  while (Serial.available() > 0) {
    uint8_t b = Serial.read();
    if (b == 0) {  // a delimiter ends the buffered frame; empty frames are ignored
      if (rx_overflow) bad_frames++;
      else if (rx_len > 0) handle_frame(rx, rx_len);
      rx_len = 0;
      rx_overflow = false;
    } else if (rx_len < MAX_ENCODED) {
      rx[rx_len++] = b;
    } else {
      rx_overflow = true;
    }
  }
}

void send_status() {
  uint8_t raw[13], encoded[16];
  raw[0] = VERSION;
  raw[1] = TYPE_STATUS;
  put_u16(raw + 2, tx_seq++);
  raw[4] = state;
  put_u16(raw + 5, last_seq);
  put_u16(raw + 7, bad_frames);
  put_u16(raw + 9, trips);
  put_u16(raw + 11, crc16_ccitt(raw, 11));
  size_t n = cobs_encode(raw, sizeof(raw), encoded);
  Serial.write((uint8_t)0);
  Serial.write(encoded, n);
  Serial.write((uint8_t)0);
}

void setup() {
  pinMode(PIN_OUTPUT_ENABLE, OUTPUT);
  pinMode(PIN_SERVO_POWER, OUTPUT);
  set_outputs(false);
  Serial.begin(115200);  // USB serial: the baud is ignored
  Wire.begin();
  Wire.setClock(400000);  // 18 channel writes take ~3 ms
  for (auto &board : boards) {
    board.begin();
    board.setOscillatorFrequency(PCA9685_OSC_HZ);
    board.setPWMFreq(SERVO_FREQ_HZ);
  }
  // One PWM tick, from the prescale the chip really uses (~4.9 us at 50 Hz).
  us_per_tick = 1e6f * (boards[0].readPrescale() + 1) / PCA9685_OSC_HZ;
  stop_pulses();
}

void loop() {
  read_serial();
  uint32_t now = millis();
  if (state == ARMED && now - last_frame_ms > WATCHDOG_MS) {
    stop_pulses();
    state = TRIPPED;
    trips++;
  }
  if (now - last_status_ms >= STATUS_PERIOD_MS) {
    last_status_ms = now;
    send_status();
  }
}
