# Sommerfeld effect of the first kind due to lateral vibration (chapter Section 3):
# rigid rotor, disc at l/3, anisotropic bearings, unbalance e, gyroscopic coupling
# (Eq. 2, 8), driven by a static PMDC motor (no inductance).
# Table 1 + Table 2 (inferred: k_m/R_a = 0.100 N·m/V, k_m^2/R_a + R_b = 0.0502 N·m·s).
# SI units throughout.
/**:
  ros__parameters:
    scenario:
      name: first_kind_lateral
      description: "Section 3: capture at 1BW (48.8 rad/s) up to 28.81 V and at 1FW (68.9 rad/s) up to 44.74 V"
    structure:
      model: lateral_rotor
      left_span: 0.3               # m, l_1 (disc at l/3 of l = 0.9 m)
      right_span: 0.6              # m, l_2
      disc_mass: 15.0              # kg, m
      polar_inertia: 0.48          # kg·m², I_p
      diametral_inertia: 0.24      # kg·m², I_d
      eccentricity: 0.001          # m, e
      unbalance_phase: 0.0         # rad, varphi
      disc_damping: 20.0           # N·s/m, R_e
      disc_tilt_damping: 1.0       # N·m·s/rad, R_ephi
      bearing_damping_x: 5.0       # N·s/m, R_x (each bearing)
      bearing_damping_y: 10.0      # N·s/m, R_y (each bearing)
      bearing_stiffness_x: 20000.0 # N/m, K_x (each bearing)
      bearing_stiffness_y: 40000.0 # N/m, K_y (each bearing)
      spin_damping: 0.0005         # N·m·s/rad, R_b
    drive:
      kind: motor                  # motor | torque
      torque_constant: 0.497       # N·m/A, k_m (Table 2, inferred)
      resistance: 4.97             # ohm, R_a (Table 2, inferred)
      inductance: 0.0              # H, static circuit (Eq. 3)
    input:
      command: 28.81               # V, default step voltage
    simulation:
      time_step: 2.0e-4            # s, RK4 step (knife-edges unchanged at 1e-4 and 5e-5)
      duration: 300.0              # s (near-threshold escapes take ~150 s)
      record_rate_hz: 500.0        # Hz
      summary_window: 20.0         # s
      capture_ratio: 0.9           # captured if mean speed < 0.9 x vibration-free speed
      whirl_limit: 1.0             # m or rad, divergence limit
    machine:                       # the machine's data sheet: enforced by the nodes and the supervisor
      rated_speed: 120.0           # rad/s: the chapter's Figs. 5-6 reach omega* = 2 (98 rad/s), x ~1.25
      supply_voltage: 60.0         # V: the chapter's largest input, 44.83 V (Fig. 5), x ~1.3
      overspeed_margin: 0.1        # the drive trips at 1.1 x rated_speed
