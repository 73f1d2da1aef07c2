# Sommerfeld effect of the second kind (chapter Section 5): asymmetric (rectangular)
# Jeffcott shaft on rigid supports, driven by a PMDC motor with inductance.
# Table 4 (shaft) + Table 5 (motor; values inferred, see docs/physics.md).
# SI units throughout. Loads with `sommer-twin --scenario second_kind` and, as a ROS 2
# parameter file, with `--ros-args --params-file config/second_kind.yaml`.
/**:
  ros__parameters:
    scenario:
      name: second_kind
      description: "Section 5: parametric-instability capture at 89.66 rad/s, escape from 83.1 V"
    structure:
      model: jeffcott_shaft
      disc_mass: 10.0            # kg, m (disc + referred shaft mass)
      spin_inertia: 0.02         # kg·m², J (Table 5, inferred)
      external_damping: 60.0     # N·s/m, c
      stiffness_eta: 80000.0     # N/m, k_eta = 4 E h (b/l)^3
      stiffness_zeta: 160000.0   # N/m, k_zeta = 4 E b (h/l)^3
      material_damping: 0.0      # s, lambda (0: no material damping)
      material_damping_torque: 1.0  # 1: include the material-damping load torque
    drive:
      kind: motor                # motor | torque
      torque_constant: 0.5       # N·m/A, k_m (Table 5, inferred)
      resistance: 5.0            # ohm, R_m (Table 5, inferred)
      inductance: 0.01           # H, L_m (Table 5, inferred)
    input:
      command: 60.0              # V, default step voltage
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
      rated_speed: 250.0         # rad/s: the chapter's largest speed, 200 rad/s (Figs. 22-23), x 1.25
      supply_voltage: 130.0      # V: the chapter's largest input, 100 V (Figs. 22-23), x 1.3
      overspeed_margin: 0.1      # the drive trips at 1.1 x rated_speed
