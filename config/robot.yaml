# Robot config: the single source of truth (shared/config.py defines the schema).
# Every key states its unit; `hexapod config --check FILE` validates a file.
# The paper's hexagonal robot (ref. [8]): leg 1 ahead, legs clockwise at 60 deg; where
# each value comes from (paper, ref. [8], tuned): docs/decisions.md D26. The rectangular
# robot: config/phantomx.yaml.

name: hx1  # -: robot id in the key space (1-32 of A-Z a-z 0-9 _ -)
leg:  # Link lengths of one leg (all six legs are alike).
  coxa_m: 0.0532  # m [0.005, 0.5]: coxa length, hip yaw axis to femur pitch axis
  coxa_drop_m: 0.0  # m [-0.2, 0.2]: femur axis height above the hip (L1z)
  femur_m: 0.1019  # m [0.01, 0.5]: femur length, femur axis to tibia axis
  tibia_m: 0.1474  # m [0.01, 0.5]: tibia length, tibia axis to foot tip
  foot_radius_m: 0.01  # m [0.001, 0.05]: radius of the spherical foot tip
body:  # Body and hip mounts. Hips are listed for legs 1..6 (see the module docstring).
  length_m: 0.25  # m [0.05, 1.0]: body box length along x
  width_m: 0.2165  # m [0.05, 1.0]: body box width along y
  thickness_m: 0.04  # m [0.005, 0.3]: body box thickness along z
  mass_kg: 2.0  # kg [0.1, 50.0]: body mass without legs
  leg_mass_kg: 0.07  # kg [0.001, 5.0]: mass of one leg, shared over its links
  hip_x_m: [0.125, 0.0625, -0.0625, -0.125, -0.0625, 0.0625]  # m [-1.0, 1.0]: hip x, legs 1..6
  hip_y_m: [0.0, -0.10825, -0.10825, 0.0, 0.10825, 0.10825]  # m [-1.0, 1.0]: hip y, legs 1..6
  hip_yaw_deg: [0.0, -60.0, -120.0, 180.0, 120.0, 60.0]  # deg [-180.0, 180.0]: mount yaw of each coxa, counter-clockwise from body +x
joints:  # Joint angle limits. Angles: coxa about +z; femur and tibia positive upwards.
  coxa_min_deg: -75.0  # deg [-180.0, 0.0]: coxa lower limit
  coxa_max_deg: 75.0  # deg [0.0, 180.0]: coxa upper limit
  femur_min_deg: -90.0  # deg [-180.0, 0.0]: femur lower limit
  femur_max_deg: 90.0  # deg [0.0, 180.0]: femur upper limit
  tibia_min_deg: -150.0  # deg [-180.0, 0.0]: tibia lower limit (knee bent down)
  tibia_max_deg: 0.0  # deg [-90.0, 180.0]: tibia upper limit (leg straight)
servo:  # Servo capability, applied by the simulator and the hardware gateway alike.
  stall_torque_nm: 1.5  # N m [0.05, 50.0]: servo stall torque (AX-12A)
  max_speed_dps: 354.0  # deg/s [10.0, 3600.0]: no-load speed (59 rpm)
  pulse_center_us: 1500.0  # us [500.0, 2500.0]: PWM pulse at the servo's centre (hardware.joint_offset_deg)
  pulse_per_rad_us: 636.6  # us/rad [50.0, 2000.0]: PWM pulse change per rad
  pulse_min_us: 500.0  # us [100.0, 3000.0]: shortest pulse ever sent
  pulse_max_us: 2500.0  # us [100.0, 3000.0]: longest pulse ever sent
gait:  # Tripod gait of the foot trajectory planner (paper eqs. 1-5).
  step_size_m: 0.1  # m [0.01, 0.3]: S_s, stride length of the fastest foot
  step_height_m: 0.04  # m [0.005, 0.2]: S_h, swing apex above the support plane
  body_height_m: 0.14  # m [0.03, 0.4]: H, body centre above the support plane
  foot_reach_m: 0.16  # m [0.05, 0.6]: horizontal distance from hip to the neutral foot position
  max_step_frequency_hz: 0.6  # Hz [0.1, 5.0]: stride frequency limit (what the servos can follow: config --check)
  min_step_frequency_hz: 0.5  # Hz [0.05, 5.0]: slowest stride: below 2 f S_s the step shrinks instead
  max_speed_mps: 0.12  # m/s [0.01, 2.0]: commanded speed limit (<= 2 f_max S_s)
  max_yaw_rate_dps: 25.0  # deg/s [1.0, 180.0]: commanded yaw rate limit
  accel_mps2: 0.2  # m/s^2 [0.01, 5.0]: speed ramp for a smooth start
  halt_decel_mps2: 2.0  # m/s^2 [0.01, 10.0]: speed ramp down on a zero or stale command (a quick halt)
  halt_hold_s: 5.0  # s [0.0, 600.0]: a halt holds the feet where they are (tripod stance) this long, then settles on six
  max_step_up_m: 0.08  # m [0.0, 0.3]: highest terrain step the planner accepts
  flat_start_radius_m: 0.7  # m [0.0, 5.0]: declared flat: unmeasured ground this near the start pose (0 = none)
  blind_footholds: hold  # -: a foothold neither measured nor declared flat: hold (do not take the step) or step (onto the last support height, or a drop's lower side beyond one, counted blind)
  tilt_takeover_per_s: 0.25  # 1/s [0.0, 5.0]: rate at which the foot heights take over the tilt command
camera:  # Depth camera mount and model (paper eq. 12, Fig. 6).
  height_m: 0.1  # m [0.0, 1.0]: H_cam: camera optical centre above the body origin
  forward_m: 0.17  # m [-0.5, 1.0]: L: camera optical centre ahead of the body origin
  tilt_deg: 45.0  # deg [0.0, 90.0]: theta_cam: downward tilt from horizontal
  left_imager_m: 0.05  # m [-0.1, 0.1]: L_I: depth origin (the left imager) left of the body centre plane
  width_px: 424  # px [16, 1920]: image width
  height_px: 240  # px [16, 1080]: image height
  fx_px: 213.5  # px [10.0, 5000.0]: focal length x
  fy_px: 213.5  # px [10.0, 5000.0]: focal length y
  cx_px: 211.0  # px [0.0, 1920.0]: principal point x
  cy_px: 117.0  # px [0.0, 1080.0]: principal point y
  min_range_m: 0.17  # m [0.01, 5.0]: nearest valid depth (closer reads 0)
  max_range_m: 3.0  # m [0.1, 20.0]: farthest valid depth (farther reads 0)
  rate_hz: 10.0  # Hz [0.5, 90.0]: depth frames per second
  baseline_m: 0.05  # m [0.01, 0.3]: stereo baseline B for the noise model
  noise_subpixel: 0.0  # px [0.0, 1.0]: disparity RMS; 0.08 like a D435, 0 = off
  median_filter_px: 0  # px [0, 7]: height service's median kernel on every depth image (odd, 0 = off)
  snapshots: 14  # 1 [1, 24]: height service: depth snapshots kept (the paper's 6)
  fill_holes: false  # -: height service: each 0 pixel takes its farthest neighbour, every depth image
timing:  # Rates and maximum input ages (design point 7).
  control_rate_hz: 50.0  # Hz [10.0, 500.0]: control tick rate (the clock)
  physics_substeps: 5  # 1 [1, 50]: physics steps per control tick
  lps_rate_hz: 10.0  # Hz [1.0, 50.0]: LPS fix rate (Marvelmind-like)
  lockstep_timeout_s: 30.0  # s [0.01, 600.0]: sim's longest wait for the command of an alive legs service
  sync_timeout_s: 30.0  # s [0.01, 600.0]: a controller's longest wait for an alive publisher's input
  max_age_imu_s: 0.1  # s [0.005, 5.0]: IMU older than this is stale
  max_age_lps_s: 0.25  # s [0.05, 10.0]: LPS fix older than this is stale (2 periods at 8 Hz: stop)
  max_age_command_s: 0.2  # s [0.01, 5.0]: motion/tilt command max age
  max_age_feet_s: 0.1  # s [0.01, 5.0]: foot targets max age (legs hold after)
  max_age_joints_s: 0.1  # s [0.01, 5.0]: joint command max age (sim/hw hold after)
  max_age_depth_s: 0.5  # s [0.05, 10.0]: depth image max age for a snapshot
  mode_period_s: 0.05  # s [0.0, 1.0]: legs repeat an unchanged control/mode this often (0: every tick)
tilt:  # Body tilt controller (paper section 3.4).
  kp: 0.5  # rad/rad [0.0, 10.0]: proportional gain on the attitude error
  ki: 5.0  # 1/s [0.0, 100.0]: integral gain (rad of command per rad s of error)
  max_deg: 15.0  # deg [0.0, 45.0]: roll/pitch command saturation
  deadband_deg: 0.2  # deg [0.0, 5.0]: errors below this are ignored
  stale_hold_s: 0.5  # s [0.0, 10.0]: hold the last command this long on stale IMU
  ease_rate_dps: 5.0  # deg/s [0.1, 100.0]: then ease to zero at this rate
guidance:  # Waypoint guidance (paper section 3.3).
  cruise_speed_mps: 0.1  # m/s [0.01, 2.0]: speed along the track
  k_cross_track: 3.0  # rad/m [0.0, 100.0]: heading correction per m cross-track
  max_intercept_deg: 45.0  # deg [0.0, 90.0]: saturation of that correction
  k_heading: 1.0  # 1/s [0.0, 20.0]: yaw rate per rad of heading error
  slow_radius_m: 0.2  # m [0.0, 5.0]: slow down within this of the last waypoint
  min_speed_mps: 0.03  # m/s [0.0, 1.0]: slowest approach speed
  lps_filter_tau_s: 0.3  # s [0.0, 5.0]: low-pass time constant of LPS position
  walk_mode: turn  # -: turn (the paper's): face the track; crab: hold yaw, walk at a crab angle
  turn_in_place_deg: 10.0  # deg [0.0, 180.0]: heading error beyond which the robot stops and turns in place
  heading_tolerance_deg: 5.0  # deg [0.5, 45.0]: turning in place ends within this of the heading wanted
sim:  # Simulator physics and sensor noise.
  gravity_mps2: 9.81  # m/s^2 [0.0, 20.0]: gravity
  foot_friction: 1.0  # 1 [0.0, 5.0]: lateral friction of the feet
  ground_friction: 1.0  # 1 [0.0, 5.0]: lateral friction of the terrain
  servo_time_constant_s: 0.04  # s [0.001, 1.0]: time constant of the simulated servo's position loop (shorter: stiffer, legs fight)
  imu_noise_deg: 0.05  # deg [0.0, 10.0]: IMU roll/pitch/yaw noise (1 sigma)
  gyro_noise_dps: 0.1  # deg/s [0.0, 50.0]: gyro noise (1 sigma)
  lps_noise_m: 0.005  # m [0.0, 0.5]: LPS position noise (1 sigma)
  seed: 1  # 1 [0, 2147483647]: noise seed
hardware:  # The real robot's devices, read by services/hw_gateway only (the sim ignores them).
  teensy_port: /dev/hexapod-teensy  # -: Teensy serial port (udev name of docker/udev/99-hexapod.rules; '': no servos)
  hedgehog_port: /dev/hexapod-hedgehog  # -: Marvelmind hedgehog serial port (udev name; '': no LPS or IMU)
  servo_baud: 115200  # baud [9600, 4000000]: Teensy link (its USB serial ignores it)
  lps_baud: 500000  # baud [9600, 4000000]: Marvelmind UART (USB CDC ignores it)
  servo_direction: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
  1.0]  # 1 [-1.0, 1.0]: +1 or -1 per joint (legs 1..6 x coxa, femur, tibia): sign of pulse change per rad
  servo_trim_us: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
  0.0]  # us [-500.0, 500.0]: per-joint pulse trim added at the centre (fine)
  joint_offset_deg: [0.0, 0.0, -75.0, 0.0, 0.0, -75.0, 0.0, 0.0, -75.0, 0.0, 0.0, -75.0, 0.0, 0.0, -75.0,
  0.0, 0.0, -75.0]  # deg [-180.0, 180.0]: joint angle at the servo's centre pulse, per joint (`hexapod calibrate` sets it)
  servo_pulse_min_us: [500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0,
  500.0, 500.0, 500.0, 500.0, 500.0, 500.0]  # us [100.0, 3000.0]: per-joint shortest pulse (within servo's range)
  servo_pulse_max_us: [2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0,
  2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0, 2500.0]  # us [100.0, 3000.0]: per-joint longest pulse (within servo's range)
  imu_accel_mps2_per_count: 0.00980665  # m/s^2 [1e-06, 1.0]: Marvelmind raw accel per count (1 mg assumed; calibrate)
  imu_gyro_dps_per_count: 0.0175  # deg/s [1e-06, 10.0]: Marvelmind raw gyro per count (assumed; calibrate)
  depth_decimation: 1  # 1 [1, 8]: RealSense decimation filter factor (1 = off)
  depth_spatial_filter: false  # -: RealSense spatial filter: magnitude 2, alpha 0.5, delta 20
  depth_temporal_filter: false  # -: RealSense temporal filter: alpha 0.4, delta 20, persistence 3
lifecycle:  # The operator's life cycle (shared/lifecycle.py): power-up, arming, standing, sitting.
  power_up: ready  # -: the sim's start: standing and armed, or seated and disarmed (on hardware the robot always powers up disarmed)
  arm_speed_dps: 30.0  # deg/s [1.0, 180.0]: joint speed while arming (to seated)
  seat_height_m: 0.05  # m [0.01, 0.4]: body origin above the feet when seated (the stance, body lowered)
  stand_up_s: 3.0  # s [0.5, 30.0]: seated to standing, and standing to seated
  max_age_operator_s: 2.0  # s [0.1, 60.0]: an arm or walk stamped longer ago (bus time) is refused
