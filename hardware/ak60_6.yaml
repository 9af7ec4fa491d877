# The CubeMars AK60-6 (KV80) elbow motor: constants of both MIT-mode CAN protocols, and the
# limits in force on the exoskeleton. Read by exoadapt.control.device (typed, checked).
#
# Sources: CubeMars AK60-6 product page and datasheet (gear 6:1, rated 3 N m, peak 9 N m,
# KV80) and the CubeMars "AK Series Module Driver User Manual" (MIT mode, both firmware
# generations), as summarised in DESIGN section 5. Values marked "identify" are nominal and
# must be measured on the rig (hardware/BRINGUP.md).
model: AK60-6
motor_id: 1
firmware: v2            # v2: firmware 1.x/2.x (11-bit ids); v3: firmware 3.x (extended ids)
gear_ratio: 6.0
pole_pairs: 14          # electrical to mechanical speed (3.x replies in ERPM); identify
# Output-side torque per phase amp. Nominal from KV80: 60 / (2 pi 80) = 0.119 N m/A at the
# rotor, times the 6:1 gear. The datasheets disagree; identify it (BRINGUP.md, step 5).
torque_constant_nm_per_a: 0.716
rotor_inertia_kg_m2: 6.0e-5     # at the rotor; reflected through the gear as J * 6^2 (nominal)
rated_torque_nm: 3.0
peak_torque_nm: 9.0
temperature_offset_c: -40       # the v2 reply's temperature byte is degC + 40 on some units

protocols:
  v2:
    extended_id: false
    command_id: 0x000           # id = command_id | motor_id
    reply_id: 0x000             # replies go to the master id (0 by default); byte 0 names the motor
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-45.0, 45.0]
    torque_nm: [-15.0, 15.0]
    kp: [0.0, 500.0]
    kd: [0.0, 5.0]
    # MIT-mode frames, 8 bytes each, hex
    enter: FFFFFFFFFFFFFFFC
    exit: FFFFFFFFFFFFFFFD
    zero: FFFFFFFFFFFFFFFE
  v3:
    extended_id: true
    command_id: 0x800           # id = 0x800 | motor_id (control mode 8: MIT)
    reply_id: 0x2900            # id = 0x2900 | motor_id (servo-mode status upload)
    position_rad: [-12.56, 12.56]
    velocity_rad_s: [-60.0, 60.0]
    torque_nm: [-12.0, 12.0]
    kp: [0.0, 500.0]
    kd: [0.0, 5.0]
    enter: FFFFFFFFFFFFFFFC
    exit: FFFFFFFFFFFFFFFD
    # 3.x zeroes through the servo command "set origin": id 0x500 | motor_id, one byte
    # (0: temporary origin, 1: permanent)
    zero_id: 0x500
    zero: "00"

# Errors reported in the reply's last byte (DESIGN section 5).
error_codes:
  v2: {0: none, 1: over_temperature, 2: over_current, 3: over_voltage, 4: under_voltage,
       5: encoder, 6: phase_current_imbalance}
  v3: {0: none, 1: over_temperature, 2: over_current, 3: over_voltage, 4: under_voltage,
       5: encoder, 6: mosfet_over_temperature, 7: stall}

# The limits in force on the exoskeleton: from the motor's 9 N m peak and 3 N m continuous
# and the elbow's range, never from the encoding ranges above.
limits:
  peak_torque_nm: 9.0
  continuous_torque_nm: 3.0
  thermal_time_constant_s: 60.0  # the window of the continuous (RMS) torque budget
  speed_rad_s: 8.0               # about 460 deg/s: the synthetic tasks reach 5 rad/s (beckon)
  position_rad: [0.05, 2.4]      # soft stops inside the mechanical stop (0 .. 2.5 rad flexion)
  temperature_c: 70.0            # motor winding: stop above
  kp_max: 100.0
  kd_max: 5.0
  # The two timeouts are set for the loop at control_rate_hz and keep their number of
  # periods at another rate (Limits.at_rate). Telemetry older than two periods is stale: a
  # lost reply then stops the motor within three. A host that stalls for longer (a busy
  # machine, not a rig's) stops healthy sessions: measure its jitter first (make bench:
  # results/bench/control_loop.json).
  control_rate_hz: 500.0
  reply_timeout_s: 0.004
  watchdog_s: 0.006              # no completed control cycle for three periods: stop

# What no command-line option or config may loosen on a real bus (socketcan): the session
# refuses to start past them, naming the cap. Lowering --rate stretches the two timeouts
# (they keep their number of periods), so they are capped in seconds, as is the rate. A
# judgement, not a standard's figure: at the 8 rad/s speed limit, 20 ms of telemetry
# unseen is 0.16 rad (9 deg) of motion the limiter did not see. The gains are capped by
# limits.kp_max and kd_max on every bus. The emulator (virtual bus) carries no wearer and
# is not held to these, so slow test machines can run it at 50 Hz.
hard_caps:
  reply_timeout_s: 0.02
  watchdog_s: 0.03
  min_control_rate_hz: 100.0

# How a session starts (exoadapt.control.session). Judgements for a worn elbow, not a
# standard's figures; each bounds what the software asks for in the first second.
start:
  # |first reference - measured angle| above this: the session is refused before any
  # torque. At kp 20, 0.2 rad asks for 4 N m; a replay or forecast that starts farther
  # from where the arm is belongs to another posture.
  max_mismatch_rad: 0.2
  # The torque limit and both gains ramp linearly from 0 to their full values over this
  # time from the first reply: the wearer feels the assistance build, never a step.
  ramp_s: 0.5
  # The commanded position reference moves no faster than this, at start and after (the
  # elbow's speed limit above: a reference that jumps asks for what the arm may not do).
  reference_rate_rad_s: 8.0
  # The motor's temperature at the first reply must lie here. An idle winding sits near
  # the room's; a reading outside means a wrong temperature_offset_c for this unit (the
  # v2 byte reads degC + 40 on some units only) or a motor still hot from the last session.
  idle_temperature_c: [0.0, 50.0]

# How a session stops. A stop (a fault, the e-stop, the end) is first damped: kp 0, kd
# damping_kd, no torque, for damped_s, so the arm and the link are slowed rather than
# dropped onto the wearer; then the zero command and the exit frame (limp). Limp at once
# for a motor error or over-temperature (the drive itself is suspect) and when the damped
# command cannot be sent. Every stop frame is sent with send_timeout_s and retried for
# retry_s: long enough to outlast one bus-off recovery with restart-ms 100
# (hardware/BRINGUP.md). A stop that could not send its exit frame is reported as failed
# (log, summary.json, exit status 3): only the hardware e-stop then removes power.
stop:
  damping_kd: 1.0        # N m s/rad; x the 8 rad/s speed limit = 8 N m, within the 9 N m peak
  damped_s: 0.3
  send_timeout_s: 0.005
  retry_s: 0.25
