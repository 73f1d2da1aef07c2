# Sommerfeld effect of the first kind due to torsional vibration (chapter Section 4):
# double Cardan (Z-configuration) driveline, flexible coupler shaft, torsion only
# (Eq. 9-17).  Table 3.  Default drive: open-loop constant torque on the input shaft;
# `--set drive.kind=motor` switches to the geared PMDC motor of Eq. 14-17.
# SI units throughout.
/**:
  ros__parameters:
    scenario:
      name: first_kind_torsional
      description: "Section 4: Zone A capture up to 474 N·m (escape 480), Zone B capture up to ~765 N·m"
    structure:
      model: cardan_driveline
      input_inertia: 0.2           # kg·m², J_m (motor rotor + input shaft)
      output_inertia: 2.8          # kg·m², J_d
      torsional_stiffness: 5796.0  # N·m/rad, k_t = G I_p / L
      material_damping: 0.002      # s, lambda (c_t = lambda k_t = 11.592 N·m·s/rad)
      load_damping: 3.0            # N·m·s/rad, R_d
      joint_angle: 1.0             # rad, beta
    drive:
      kind: torque                 # torque | motor
      torque_constant: 5.0         # N·m/A, k_m (geared motor, used when kind = motor)
      resistance: 10.0             # ohm, R_m
      inductance: 0.01             # H, L_m
    input:
      command: 480.0               # N·m (torque drive) or V (motor drive)
    simulation:
      time_step: 1.0e-4            # s, RK4 step
      duration: 80.0               # s
      record_rate_hz: 1000.0       # Hz
      summary_window: 10.0         # s
      capture_ratio: 0.9           # captured if mean output speed < 0.9 x vibration-free speed
      whirl_limit: 20.0            # rad, twist magnitude treated as divergence
    machine:                       # the machine's data sheet: enforced by the nodes and the supervisor
      rated_speed: 450.0           # rad/s (output shaft): 4 kV holds ~364 rad/s (Fig. 13's ramp), x ~1.25
      supply_voltage: 5000.0       # V, geared motor: Fig. 13's 4 kV x 1.25 (holds ~455 rad/s)
      torque_limit: 1000.0         # N·m, torque drive: the chapter's largest input, 770 N·m (Fig. 12), x 1.3
      overspeed_margin: 0.1        # the drive trips at 1.1 x rated_speed
