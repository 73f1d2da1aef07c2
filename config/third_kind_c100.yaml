# Sommerfeld effect of the third kind (chapter Section 6): the Section 5 asymmetric
# Jeffcott shaft with material damping lambda (Eq. 26-27), driven by a PMDC motor.
# Table 4 (shaft) + Table 5 (motor; values inferred, see docs/physics.md).
# SI units throughout. Loads with `sommer-twin --scenario third_kind_c100` and, as a ROS 2
# parameter file, with `--ros-args --params-file config/third_kind_c100.yaml`.
/**:
  ros__parameters:
    scenario:
      name: third_kind_c100
      description: "Section 6, c = 100: captured 45.1-69.8 V, escapes from 69.9 V, permanent capture near 151.9 rad/s from 75.9 V"
    structure:
      model: jeffcott_shaft
      disc_mass: 10.0            # kg, m (disc + referred shaft mass)
      spin_inertia: 0.02         # kg·m², J (Table 5, inferred)
      external_damping: 100.0    # N·s/m, c
      stiffness_eta: 80000.0     # N/m, k_eta = 4 E h (b/l)^3
      stiffness_zeta: 160000.0   # N/m, k_zeta = 4 E b (h/l)^3
      material_damping: 0.002    # s, lambda (Eq. 26; the chapter writes s^-1)
      material_damping_torque: 1.0  # 1: include the material-damping load torque
    drive:
      kind: motor                # motor | torque
      torque_constant: 0.5       # N·m/A, k_m (Table 5, inferred)
      resistance: 5.0            # ohm, R_m (Table 5, inferred)
      inductance: 0.01           # H, L_m (Table 5, inferred)
    input:
      command: 70.0              # V, default step voltage
    initial:
      x_dot: 0.1                 # m/s, 1 kg·m/s impulse on the 10 kg disc
    simulation:
      time_step: 2.0e-4          # s, RK4 step (knife-edges unchanged at 1e-4 and 5e-5)
      duration: 60.0             # s
      record_rate_hz: 1000.0     # Hz
      summary_window: 10.0       # s
      capture_ratio: 0.9         # captured if mean speed < 0.9 x V/k_m
      whirl_limit: 1.0           # m, whirl radius treated as divergence
    machine:                     # the machine's data sheet: enforced by the nodes and the supervisor
      rated_speed: 250.0         # rad/s: the chapter's stability maps span 200 rad/s (Figs. 27-28), x 1.25
      supply_voltage: 130.0      # V: Section 5's shaft and motor, 100 V largest input, x 1.3
      overspeed_margin: 0.1      # the drive trips at 1.1 x rated_speed
