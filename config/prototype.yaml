# Parameters of the landing gear of "Modelling and Control of Helicopter Robotic Landing Gear
# for Uneven Ground Conditions" (Tables 1 and 2, Section VI-A), in the ROS 2 parameter file
# format: `ros2 run rlg <node> --ros-args --params-file config/prototype.yaml`.
# `rlg sim` reads the same file without ROS (rlg_sim.load_params), from `/**` and `sim_plant`.
# SI units and radians throughout; the unit is in each key's name.
# Every value the paper does not give is marked CHOICE, with the reason next to it.

/**:
  ros__parameters:
    # Every node's callback dispatch: events (rclpy's EventsExecutor) or single.
    executor: events
    gravity_m_s2: 9.81
    leg:                       # Table 1; masses concentrated at the link ends (Section II-A)
      m1_kg: 0.1               # upper link (hip-knee), mass at the knee
      m2_kg: 0.15              # lower link (knee-foot), mass at the foot
      l1_m: 0.0935
      l2_m: 0.1045
    base:
      length_m: 0.1            # D, hip to hip; the point mass's CoM is at its centre (II-B)
      mass_kg: 3.0             # m, whole system including the external weight and the legs
      inertia_kg_m2: 0.08      # I, Section VI-A
      # point_mass: the paper's Section II-B, m and I at the base's centre; the legs feel the
      # base's motion but their own motion does not push back on it. multibody: base and legs
      # as one system (rlg_sim.model.multibody), the legs' point masses where eq. 7-8 put them; the
      # base body keeps the rest: m - 2 (m1 + m2) and I less the legs' point masses about the
      # base's centre at the descent posture, so the totals are the above there.
      # CHOICE: point_mass, the paper's model (its figures and the tests). multibody changes
      # the paper's landing little (roll 0.2 s after touchdown -0.17 deg, tip-over under a
      # roll gust 0.01-0.02 s sooner) but is what a leg swung in the air does to the base
      # (README, bench/bench_multibody.py).
      dynamics: point_mass     # point_mass | multibody
    motor:
      max_torque_nm: 1.76      # Table 1, AX-18A (18 kgf cm); joint torques saturate here
      # CHOICE: 0. The AX-18A's 254:1 gearing reflects its rotor inertia (N^2 J_rotor) onto
      # the joint, but ROBOTIS publishes no rotor inertia. The model stays stable without it
      # (the joint PD is integrated implicitly), so it is left out unless measured.
      armature_kg_m2: 0.0
    # The joints' servos in the simulation: pid = Table 2's PID below, the paper's simulation
    # (its figures); ax18a = what the prototype's AX-18As run with "the default manufacturing
    # settings": the compliance law on the position error in ticks, PWM duty, the motor's
    # torque-speed line (rlg_sim.model.ax18a). The registers are the servos' own (raw units);
    # servo_bridge writes the RAM ones (26-29, 48) to the real servos at bring-up, reads them
    # back, and checks the EEPROM ones (14, 18), so the prototype runs what is simulated.
    servo:
      model: pid               # pid | ax18a
      cw_compliance_margin: 1  # factory defaults: margin 1 tick (0.29 deg) ...
      ccw_compliance_margin: 1
      cw_compliance_slope: 32  # ... slope 32 (acts as 32 ticks, about 9.4 deg) ...
      ccw_compliance_slope: 32
      punch: 32                # ... punch 32 of 1023
      max_torque: 983          # factory EEPROM value (96 % duty)
      alarm_shutdown: 36       # factory: overheating and overload switch the output off
      # CHOICE: 12 V, the datasheet's rating point (a 3S LiPo gives 11.1-12.6 V).
      supply_voltage_v: 12.0
      # 18 kgf cm at 12 V (Table 1; the datasheet's "1.8 N m" is this figure rounded): the
      # motor's stall torque and the load register's full scale (servo_bridge reads it too).
      stall_torque_nm: 1.76
      no_load_speed_rad_s: 10.16  # datasheet, 97 rpm at 12 V
      # CHOICE: ROBOTIS publishes no friction. 0.03 N m (under 2 % of stall) of Coulomb
      # friction at the output, no viscous part beyond the motor's back-EMF, as the order of
      # what Rhoban/bam identifies for Dynamixel MX servos; both are fit targets (rlg fit).
      friction_nm: 0.03
      viscous_friction_nm_s_per_rad: 0.0
      # CHOICE: the manuals do not say how long the load must sit at the limit before the
      # overload error; 1 s, longer than a landing's impact.
      overload_time_s: 1.0
    # Table 2. CHOICE: D acts on the error rate (reference rate minus joint rate), the
    # textbook PID. With D on the joint rate alone the joints lag their references by
    # Kd/Kp = 60 ms, and that lag makes the level loop rock the gear over (test_landing.py).
    joint_pid:
      kp_nm_per_rad: 75.0
      ki_nm_per_rad_s: 40.0
      kd_nm_s_per_rad: 4.5
      derivative_on: error     # error | measurement
      # CHOICE: the reference rate for D is filtered (first order, 10 ms), the usual
      # derivative filter: the IMU's 200 Hz estimate moves the references in 5 ms steps,
      # and differentiated raw each step kicks the D term into the torque limit.
      reference_rate_filter_s: 0.01
    level_controller:          # eq. 25-27, Table 2
      # CHOICE: the paper's error is in degrees: Kp 0.0025 m/deg and Ki 0.025 m/(deg s) level
      # the base in under 1 s as reported; read per radian they would take about 2 s.
      # Stored per radian: 0.0025 * 180/pi and 0.025 * 180/pi.
      kp_m_per_rad: 0.1432394
      ki_m_per_rad_s: 1.432394
      # CHOICE: height change clamped to +-4 cm so foot targets stay inside the reach
      # (0.15 m nominal; the leg reaches 0.011 to 0.198 m); the integral stops there (anti-windup).
      max_height_change_m: 0.04
      # The law: pi = the paper's eq. 25 (inclination only); pi_rate_load adds
      # rate_gain * roll rate (gyro) and load_gain * (left - right hip effort, low-passed), the
      # roll plus foot-force fusion reported for ship-deck gear (rlg_sim.model.controllers).
      law: pi                  # pi | pi_rate_load
      # CHOICE (a 5 x 5 gain grid on the paper's landing, 20 deg, 1.2 m/s, deck and rough
      # ground, run as one batch): 0.01 m per rad/s damps the tilt the moment the first foot
      # lands (max roll 4.1 instead of 5.0 deg on the paper's landing, peak torque on 20 deg
      # 1.5 instead of 1.76 N m, rough ground levelled in 0.32 instead of 1.07 s); 0.005 m per
      # N m of hip-load difference shifts the gear onto the unloaded leg early. From 0.02 m/N m
      # the load term fights the level loop at rest (the hip loads of a level gear on a slope
      # differ) and holds joints at the motor limit.
      rate_gain_m_per_rad_s: 0.01
      load_gain_m_per_nm: 0.005
      # CHOICE: 20 ms low-pass on the hip efforts: removes the impact spike, keeps the load shift.
      load_filter_s: 0.02
    posture:
      # CHOICE: descent posture of each foot in its hip frame (eq. 7-8: y < 0 below the hip,
      # x < 0 outward, the knee pointing outward). 15 cm below the hip leaves +-4 cm of travel;
      # 5 cm outward gives a 0.2 m stance (0.16 m with 3 cm: settles in 1.2 s instead of
      # 0.25 s) and makes the hip servos feel the landing load, which is what the paper's
      # touchdown detection reads.
      foot_x_m: -0.05
      foot_y_m: -0.15
    control_rate_hz: 1000.0    # Section VI-C: 1 ms cycle in the simulations
    touchdown:
      # CHOICE: contact is declared when the hip or knee effort of a leg departs from its
      # in-flight value by more than the threshold for the debounce time; it is released below
      # the release level (hysteresis). The in-flight efforts hold the legs' own weight
      # (about 0.1 N m); the landing load adds about 0.4 N m at the hip and 0.6 N m at the knee.
      effort_threshold_nm: 0.25
      effort_release_nm: 0.1
      debounce_s: 0.005

touchdown_detector:
  ros__parameters:
    # The thresholds are touchdown.* above (rlg sim's detector is the same one).
    watch_knees: true          # also watch the knees (the paper watches the hips)
    # CHOICE: the in-flight baseline follows slow changes of the legs' holding torque (posture,
    # thrust) over 0.2 s; a touchdown departs from it within milliseconds.
    baseline_tau_s: 0.2
    max_sample_gap_s: 0.1      # a longer gap in joint_states counts as this long
    diagnostics_period_s: 1.0
    # The largest effort servo_bridge can publish (full duty at 25 V against the speed
    # register's fastest reading, the back-EMF corrected; rlg_sim.model.ax18a): beyond it a message
    # is no servo's reading.
    effort_limit_nm: 5.727
    # CHOICE: a stamp more than 1 s ahead of the node's clock is refused (a clock offset
    # between machines, or a sim clock behind its samples, stays well under it).
    max_stamp_lead_s: 1.0

level_controller:
  ros__parameters:
    # The gains, the law, the posture and the link lengths are level_controller.*, posture.*
    # and leg.* above (the same values rlg sim runs).
    rate_hz: 200.0             # command rate while no IMU sample triggers one (trigger: timer)
    imu_timeout_s: 0.05        # imu/data older than this stops the commands (10 samples)
    reach_margin_m: 0.005      # foot targets stay this far inside the leg's reach
    engage_on_touchdown: true
    state_rate_hz: 200.0       # level_controller/state at most this often
    # imu: each imu/data sample is answered by one command (least latency; rlg launch runs
    # lockstep on it); timer: commands at rate_hz.
    trigger: imu
    # Simulation in lockstep (rlg launch sim sets it): answer each sample only once the
    # detector's touchdown/state has caught up with it, waiting at most detector_timeout_s.
    wait_for_detector: false
    detector_timeout_s: 2.0
    # CHOICE: the detector answers every joint_states; 0.1 s of joint_states (20 samples)
    # without its touchdown/state means it is gone, and the controller detects touchdown
    # itself with the same rule (touchdown.* above) rather than never levelling.
    detector_silence_s: 0.1
    # CHOICE: a stamp more than 1 s ahead of the node's clock is refused (a clock offset
    # between machines, or a sim clock behind its samples, stays well under it).
    max_stamp_lead_s: 1.0

sim_plant:
  ros__parameters:
    ground:                    # Section III
      stiffness_n_m: 1500.0    # k, Section VI-A
      damping_n_s_m: 30.0      # b, Section VI-A
      # CHOICE: rubber foot tips on wood or concrete: static 0.6, dynamic 0.5. Both above
      # tan(12 deg) = 0.21, so the paper's slope holds the feet once they have landed.
      mu_static: 0.6
      mu_dynamic: 0.5
      # CHOICE: the stick phase (eq. 16) uses the normal spring and damper (k, b) tangentially.
      tangential_stiffness_n_m: 1500.0
      tangential_damping_n_s_m: 30.0
    terrain:
      # slope: one plane, rising toward the left (uphill left leg, as in the paper) by slope_rad.
      # step: flat ground, step_height_m higher for x > step_x_m (world x, to the right).
      # per_foot: each foot on its own plane (left_/right_ height and slope).
      # rough: the slope plus seeded random bumps (rough_*) along the ground.
      # deck: the slope as a ship deck that rolls and heaves sinusoidally (deck_*).
      kind: slope
      slope_rad: 0.2094395     # 12 deg, Section VI-A
      step_x_m: 0.0
      step_height_m: 0.0
      left_height_m: 0.0
      right_height_m: 0.0
      left_slope_rad: 0.0
      right_slope_rad: 0.0
      # rough: a sum of 6 sinusoids along the ground with random phases and wavelengths
      # log-spread over one octave around rough_wavelength_m, scaled to this RMS height.
      # CHOICE: 5 mm RMS at 10 cm: gravel and tufts under a 20 cm stance, bump slopes of
      # about 0.3, the same order as the gear's own 4 cm of leg travel.
      rough_amplitude_m: 0.005
      rough_wavelength_m: 0.1
      rough_seed: 0
      # deck: rolls by amplitude * sin(2 pi t / period) about an axis roll_axis_depth_m below
      # the deck point under the gear, and heaves by amplitude * sin(2 pi t / period).
      # CHOICE: a motion-platform test of the scaled gear: 5 deg roll over 4 s, 2 cm heave
      # over 2.5 s (ship decks in sea state 4 roll a few degrees over 5-10 s); the axis at the
      # deck (0 m) adds no sway.
      deck_roll_amplitude_rad: 0.0872665
      deck_roll_period_s: 4.0
      deck_heave_amplitude_m: 0.02
      deck_heave_period_s: 2.5
      deck_roll_axis_depth_m: 0.0
    wind:
      # Disturbance on the base: a steady lateral force (+x, to the right) and roll moment
      # (clockwise positive, right side down), plus a (1 - cos) gust of the given peaks that
      # starts at gust_start_s and lasts gust_duration_s. CHOICE: all zero (the paper's calm
      # air); `rlg sim --wind-force`, `--gust-force` ... set them.
      force_n: 0.0
      moment_nm: 0.0
      gust_force_n: 0.0
      gust_moment_nm: 0.0
      gust_start_s: 1.6
      gust_duration_s: 0.5
    scenario:
      descent_rate_m_s: 0.5    # Section VI-A
      # CHOICE: the base CoM starts 1.0 m above the ground below it, already descending at the
      # descent rate, so the uphill foot touches at about 1.7 s as in Figure 5.
      start_height_m: 1.0
      duration_s: 5.0
      # CHOICE: C of eq. 14, 30 N s/m: a 0.1 s descent-rate time constant for the 3 kg gear.
      thrust_gain_n_s_m: 30.0
      # CHOICE: the paper is silent on thrust after touchdown. The rotor unloads: thrust falls
      # linearly from its eq. 14 value to zero over this time after first contact, so the gear
      # ends up carrying the full weight (Figure 7 shows the weight moving onto the joints).
      thrust_release_s: 0.3
      # CHOICE: |roll| above this counts as tipped over (the base would hit the ground first).
      tip_over_roll_rad: 0.7853982
    envelope:
      # Outcome of a landing (rlg sim and rlg sweep), checked in this order after tip-over.
      # CHOICE: a foot that slides more than 5 cm in total has left its landing spot (the
      # paper's landing slips 1-2 cm); a joint at the motor limit for more than 0.2 s in total
      # overloads the servo (the AX-18A's overload protection trips within about a second);
      # the level controller's height change pinned at its limit or a foot target outside the
      # reach for more than 0.5 s means the ground needs more travel than the legs have.
      slide_limit_m: 0.05
      torque_saturation_limit_s: 0.2
      reach_saturation_limit_s: 0.5
    # Physics sub-steps per control period: the physics step is 1 / (control_rate_hz * n).
    # The joint PD is integrated implicitly, contact explicitly. CHOICE: 0.5 ms. At 1 ms the
    # landing converges to < 0.5 % except the slip (the left foot makes a hop that finer steps
    # do not); from 0.5 ms halving changes every result by < 2 % (test_landing.py,
    # bench/bench_sim.py).
    physics_substeps: 2
    # How the simulated gear runs as a node (not the model): rates on sim time, the clock.
    real_time_factor: 1.0      # 0: as fast as the machine allows
    joint_states_rate_hz: 200.0
    truth_rate_hz: 200.0       # sim/* ground truth
    imu_rate_hz: 0.0           # 0: imu_node's rate_hz below, as rlg sim
    config_file: ""            # whose imu_node and servo_bridge sections; "": this file
    lockstep: false            # rlg launch sim turns it on
    lockstep_timeout_s: 2.0
    steps_per_tick: 0          # 0: one IMU period per wall-timer tick
    clock_rate_hz: 1000.0
    imu_seed: 0
    imu_frame_id: imu_link
    command_timeout_s: 0.5     # as servo_bridge's watchdog
    autostart: true
    autostart_wait_s: 0.0
    start_match_timeout_s: 10.0
    # topics: joint_states and joint_commands; pty: emulated AX-18As for servo_bridge (their
    # calibration is servo_bridge's section below)
    servo_interface: topics
    servo_link_path: /tmp/rlg_sim_servos

imu_node:
  ros__parameters:
    # MPU-6050 on the base (Section V). `device: emulated` runs the register-level emulator
    # instead (tests, demos without hardware); i2c opens /dev/i2c-<i2c_bus> with smbus2.
    device: i2c
    i2c_bus: 1
    i2c_device_path: ""        # overrides i2c_bus when set, e.g. /dev/i2c-1
    i2c_address: 104           # 0x68 (AD0 low); 105 = 0x69
    accept_clone: false        # true also accepts WHO_AM_I 0x98 (clone boards)
    # CHOICE: +-8 g because touchdown impacts of a few g clip the +-2 g range; +-500 deg/s
    # covers the base's roll rates (about 80 deg/s while it tilts onto the slope).
    accel_range_g: 8
    gyro_range_dps: 500
    # CHOICE: DLPF 2 (94 Hz accel / 98 Hz gyro, 3 ms delay) with a 1 kHz output rate:
    # below the 200 Hz read rate's Nyquist band edge it still passes the landing's motion.
    dlpf_cfg: 2
    sample_rate_div: 0
    rate_hz: 200.0             # read + publish rate (the chip and filter sustain 1000)
    frame_id: imu_link         # at the sensor, with the base's axes (mounting applied)
    # Which sensor axis (with sign) points along the base's x (forward, roll axis) and z (up).
    mount_forward_axis: "+x"
    mount_up_axis: "+z"
    # Tilt Kalman filter, SI. q_angle is the classic 0.001 deg^2/s. CHOICE: q_bias
    # 1e-4 deg^2/s^3 and r_measure 10 deg^2 instead of the classic 0.003 and 0.03: lateral
    # accelerations after touchdown, and of the gear rocking on the ground, would otherwise
    # pull the estimate by degrees and the level loop into a limit cycle
    # (rlg_nodes/simulated_gear/imu.py, test/test_sim_imu.py, test/test_landing_with_imu.py).
    filter_q_angle_rad2_per_s: 3.0461741978670857e-07
    filter_q_bias_rad2_per_s3: 3.0461741978670857e-08
    filter_r_measure_rad2: 0.0030461741978670856
    # CHOICE: R above is the variance at 200 Hz; the per-sample R scales with rate_hz so the
    # filter behaves the same at any rate (0: per sample, the classic filter: at 1 kHz the
    # landing's roll estimate then errs 0.065 deg RMS instead of 0.016).
    filter_r_rate_hz: 200.0
    # accelerometer trusted fully below | |a| - g | / g = 0.1, not at all above 0.2
    filter_trust_full_below: 0.1
    filter_trust_none_above: 0.2
    # datasheet noise densities (400 ug/sqrt(Hz), 0.005 deg/s/sqrt(Hz)) -> message covariances
    accel_noise_density_mps2_per_sqrt_hz: 0.00392266
    gyro_noise_density_rad_s_per_sqrt_hz: 8.726646259971648e-05
    # measured once on a level bench (sensor axes); never estimated at start-up
    accel_offset_mps2: [0.0, 0.0, 0.0]
    # stationary gyro calibration at start-up: 500 samples (2.5 s at 200 Hz)
    calibration_samples: 500
    calibration_attempts: 10
    calibration_max_gyro_std_rad_s: 0.01
    calibration_max_accel_std_mps2: 0.2
    read_retries: 2
    frozen_after_reads: 50     # identical 14-byte samples in a row = frozen sensor
    diagnostics_period_s: 1.0
    # device: emulated only: the emulator's noise seed, attitude at rest and I2C error rate
    emulated_seed: 0
    emulated_roll_rad: 0.0
    emulated_pitch_rad: 0.0
    emulated_error_rate: 0.0
    # true: configure and activate at start-up (one command); false: unconfigured until a
    # lifecycle manager (rlg launch hardware) configures and activates it
    autostart: true

servo_bridge:
  ros__parameters:
    port: /dev/ttyUSB0         # U2D2 / USB2Dynamixel / FTDI cable to the ArbotiX-M (pass-through)
    baud_rate: 1000000         # AX-18A factory rate (baud register 1)
    # joint order: left_hip, left_knee, right_hip, right_knee (sensor_msgs/JointState names)
    servo_ids: [1, 2, 3, 4]
    # joint = direction * (servo - zero_offset); servo angle 0 rad = tick 512, CCW positive.
    # CHOICE (calibrate on the prototype): each horn is mounted so that the servo centre is the
    # descent posture (foot 15 cm below and 5 cm outward of the hip): hip theta1 = 2.58 rad,
    # knee theta2 = -1.29 rad in the leg model's angles (eq. 7-8). The right leg is the mirror
    # image of the left, so its servos turn the other way (direction -1).
    zero_offsets_rad: [-2.58, 1.29, 2.58, -1.29]
    directions: [1, 1, -1, -1]
    # CHOICE: hip from 1.2 rad (link 1 pointing inward of straight down) to 3.0 rad (almost
    # horizontal outward); knee from -2.6 rad (folded) to -0.2 rad (short of straight, where the
    # leg is singular). Each limit is inside the servo's 300 degrees with the offsets above.
    lower_limits_rad: [1.2, -2.6, 1.2, -2.6]
    upper_limits_rad: [3.0, -0.2, 3.0, -0.2]
    rate_hz: 100.0
    # CHOICE: 0 us instead of the factory 500 us: the factory delay would add 2 ms a cycle.
    return_delay_us: 0
    torque_limit_fraction: 1.0
    retries: 1
    comm_fault_timeout_s: 0.5
    # dynamixel_sdk's LATENCY_TIMER only sizes its reply timeout (2 L + 2 ms = 34 ms). Lower it
    # (e.g. 4) once the adapter's latency timer is set to 1 ms, so a missing servo costs less.
    latency_timer_ms: 16
    # CHOICE: the level controller commands at 100 Hz+; 0.5 s of silence means it has stopped.
    command_timeout_s: 0.5
    # CHOICE: the paper's "not fully extend/retract" fault: 0.1 rad (about 6 deg) from the
    # setpoint for 1 s (plus the travel time at a commanded speed limit).
    tracking_tolerance_rad: 0.1
    tracking_timeout_s: 1.0
    # CHOICE: relax, as the paper's prototype is switched off on a fault.
    fault_action: relax
    torque_on_start: true      # torque on at activate, goals = present positions first
    # on deactivate: relax = torque off, hold = torque stays on at the present positions
    deactivate_action: relax
    autostart: true            # false: unconfigured until a lifecycle manager steps it up
    diagnostics_rate_hz: 2.0
    # CHOICE: a joint_commands stamp more than 1 s ahead of the node's clock is refused (a clock offset
    # between machines, or a sim clock behind its samples, stays well under it).
    max_stamp_lead_s: 1.0

bag_recorder:
  ros__parameters:
    # bags are created as <output_dir>/<bag_name>; an empty name gives rlg_YYYYMMDD-HHMMSS.
    # An existing bag is never written to: the recorder refuses to start.
    output_dir: bags
    bag_name: ""
    # the node graph's topic contract, /clock and the simulator's ground truth (relative names)
    topics: [imu/data_raw, imu/data, imu/roll, imu/pitch, joint_states, joint_commands,
             diagnostics, touchdown, touchdown/left, touchdown/right, level_controller/state,
             sim/roll, sim/base_pose, sim/contact/left, sim/contact/right, sim/slip,
             /clock, gear/markers, gear/transforms, robot_description]
    discovery_period_s: 0.5
    # CHOICE: a killed recorder loses at most this much; each flush ends an MCAP chunk (a few
    # kB at the gear's rates), so 0.25 s keeps the index small and the loss short.
    flush_period_s: 0.25
    chunk_size_bytes: 1048576
    compression: none          # or zstd (MCAP chunk compression)
    fsync: true                # each flushed chunk survives a power loss too
    # CHOICE: 1 s of the fastest topic (1 kHz) queued per subscription before anything drops
    queue_depth: 1000
    # /tf (tf2_msgs/TFMessage) built from gear/transforms, one message per visualizer tick:
    # Foxglove's 3D panel and `ros2 bag play` then animate the gear's URDF from the bag.
    write_tf: true

gear_visualizer:
  ros__parameters:
    # CHOICE: 30 Hz on the wall clock, a display's rate: a tick costs about a millisecond of
    # Python, so the visualizer stays a few percent of a core beside the 200-1000 Hz loop.
    rate_hz: 30.0
    config_file: ""            # whose model, terrain and servo_bridge limits; "": this file
    # CHOICE: 5 mm per N: the gear's 15 N per foot at rest draws as a 7.5 cm arrow, about
    # half a leg.
    force_scale_m_per_n: 0.005
    # CHOICE: 8 cm of ground either side of each foot: more than a landing's slip (1-2 cm)
    # and a bump's wavelength (10 cm), and the two strips (feet 0.2 m apart) stay apart.
    ground_half_width_m: 0.08
    diagnostics_period_s: 1.0
    # CHOICE: 10. A display gives way: when the two cores are busy, the plant, the detector
    # and the controller get the CPU first, and the picture comes late instead of the loop.
    niceness: 10
