# The chapter's numbers and the tolerances the tests hold the twin to.
#
# Owned by the tests, not by sommer_twin/reproduce: the report computes the twin's values
# (and its own verdicts), these entries judge them.  Loosening a tolerance in the package
# does not loosen a test.  Sources: the chapter's text, errata applied as listed in
# docs/physics.md.  Units SI (V, N·m, rad/s, rad, m, s).
#
# Each entry judges one report row by id:
#   chapter + abs | rel    |twin - chapter| <= abs (or rel * |chapter|)
#   range: [lo, hi]        lo <= twin <= hi
#   twin: "text"           the row's twin value, exactly
#   measured: {k: v}       the row's raw measured values, exactly
#   each: key              every value of the measured list `key` within chapter +- abs
#   increasing: key        the measured list `key` strictly increases
#   greater: [[a, b], ...] measured[a] > measured[b] for each pair
#   zones_in_order: [...]  measured zones are these, at increasing times

analyses:   # sommer_twin.reproduce.analyses (Sections 3.1-3.2, 4.1, 5.2-6.2)
  S3-crit-1BW: {chapter: 48.78, abs: 0.05}         # chapter prints 48.97 (transposition): 48.77-48.79
  S3-crit-1FW: {chapter: 68.9, abs: 0.05}
  S3-crit-2BW: {chapter: 132.8, abs: 0.05}
  S3-dominant-1BW: {twin: "phi_y*, x*"}
  S3-dominant-1FW: {twin: "phi_x*, y*"}
  S3-V-1BW-up: {chapter: 28.81, abs: 0.01}
  S3-V-1BW-down: {chapter: 26.43, abs: 0.01}
  S3-V-1FW-down: {chapter: 37.77, abs: 0.01}
  S3-V-1FW-up: {chapter: 44.83, abs: 0.01}
  S3-jump-1BW: {chapter: 57.07, abs: 0.1}
  S3-jump-1FW: {chapter: 89.1, abs: 0.1}
  S3-band1-low: {chapter: 48.79, abs: 0.1}
  S3-band1-high: {chapter: 51.1, abs: 0.1}
  S3-band2-low: {chapter: 68.9, abs: 0.1}
  S3-band2-high: {chapter: 72.7, abs: 0.1}
  S3-oppoints-25V: {chapter: 1, abs: 0}
  S3-oppoints-35V: {chapter: 1, abs: 0}
  S3-oppoints-40V: {chapter: 3, abs: 0}
  S5-c60-u1: {chapter: 89.65, abs: 0.02}            # 89.63-89.65
  S5-c60-u2: {chapter: 126.2, abs: 0.05}
  S5-c60-nothreshold: {twin: none}
  S5-c0-u1: {chapter: 89.44, abs: 0.01}
  S5-c0-u2: {chapter: 126.49, abs: 0.01}
  S5-c0-nothreshold: {twin: none}
  S5-k04-u1: {chapter: 69.28, abs: 0.01}
  S5-k04-u2: {chapter: 105.8, abs: 0.05}
  S5-k04-nothreshold: {twin: none}
  S6-c60-u1: {chapter: 89.7, abs: 0.1}
  S6-c60-u2: {chapter: 126.2, abs: 0.05}
  S6-c60-th: {chapter: 133.2, abs: 0.05}
  S6-c100-u1: {chapter: 90.0, abs: 0.05}
  S6-c100-u2: {chapter: 125.7, abs: 0.05}
  S6-c100-th: {chapter: 151.9, abs: 0.05}
  S5-floquet-vs-rotating: {chapter: 0.0, abs: 1.0e-4}
  S5-map-c0-low: {chapter: 0.8164966, abs: 1.0e-4}  # sqrt(2/3)
  S5-map-c0-high: {chapter: 1.1547005, abs: 1.0e-4} # sqrt(4/3)
  S5-map-vanish: {chapter: 370.0, abs: 2.0}         # chapter prints 365; the notes' erratum ~370
  S5-map-3d: {twin: monotone}
  S5-map-k04-low: {chapter: 69.28, abs: 0.01}
  S5-map-k04-high: {chapter: 105.8, abs: 0.05}
  S5-map-k04-capture-V: {chapter: 34.6, abs: 0.05}
  S4-omega-n0: {chapter: 176.21, abs: 0.005}
  S4-a2: {chapter: 0.5969, abs: 5.0e-5}
  S4-a4: {chapter: 0.1781, abs: 5.0e-5}
  S4-a6: {chapter: 0.0532, abs: 5.0e-5}
  S4-a8: {chapter: 0.0159, abs: 5.0e-5}
  S4-zoneA: {chapter: 88.1, abs: 0.01}              # omega_n0 / 2

transients:  # sommer_twin.reproduce.transients, by section
  "3":
    s3_step_threshold_1bw: {range: [28.80, 28.815]}   # 28.80 V captured, 28.81 V escapes (knife-edge)
    s3_post_jump_speed_1bw: {chapter: 57.07, abs: 0.1}
    s3_knife_edge_1bw: {measured: {captured: [true, false]}}
    s3_dominant_whirl_1bw: {greater: [[x, y], [phi_y, phi_x]]}
    s3_convergence_1bw: {measured: {captured: [true, false]}}
    s3_step_threshold_1fw: {range: [44.73, 44.745]}   # 44.73 V captured, 44.74 V escapes
    s3_post_jump_speed_1fw: {chapter: 89.1, abs: 0.3}
    s3_knife_edge_1fw: {measured: {captured: [true, false]}}
    s3_dominant_whirl_1fw: {greater: [[y, x], [phi_x, phi_y]]}
    s3_convergence_1fw: {measured: {captured: [true, false]}}
  "4":
    s4_mean_speed_200: {chapter: 62.1, rel: 0.01}
    s4_mean_speed_300: {chapter: 78.5, rel: 0.01}
    s4_mean_speed_474: {chapter: 94.7, rel: 0.015}
    s4_mean_speed_480: {chapter: 148.5, rel: 0.01}
    s4_mean_speed_540: {chapter: 156.0, rel: 0.01}
    s4_mean_speed_770: {chapter: 237.0, rel: 0.01}
    s4_zone_a_capture_escape: {measured: {captured: [true, false]}}   # 474 N·m captured, 480 escapes
    s4_peak_twist_474: {chapter: 0.38, abs: 0.01}
    s4_zone_b_capture_540: {measured: {captured: [true]}}
    s4_escape_time_480: {chapter: 20.0, abs: 2.0}                      # "near 20 s"
    s4_zone_b_escape_torque: {range: [760.0, 775.0]}                   # 765-770; independent run 760-765
    s4_convergence_zone_b: {measured: {captured: [true, false]}}
    s4_motor_ramp_zones: {zones_in_order: [A, B1, B2, C, D]}
  "5":
    s5_linear_below_44_83: {chapter: 0.0, abs: 0.01}                  # Omega = V / k_m below 44.83 V
    s5_capture_speed: {chapter: 89.66, abs: 0.05, each: speeds}
    s5_escape_threshold: {range: [83.0, 83.105]}                      # 83.0 V captured, 83.1 V escapes
    s5_whirl_zero_on_escape: {chapter: 0.0, abs: 1.0e-6}
    s5_convergence: {measured: {captured: [true, false]}}
    s5_coast_down_boundary: {chapter: 63.1, abs: 0.05}
    s5_coast_down_capture: {chapter: 89.66, abs: 0.05}
    s5_kappa04_capture_speed: {chapter: 69.28, abs: 0.05, measured: {captured: [true]}}
    s5_kappa04_escape: {chapter: 102.0, abs: 1.0}                     # "at about 102 V"
  "6":
    s6_c60_never_escapes: {chapter: 89.65, abs: 0.05, each: speeds}   # captured 45-150 V
    s6_c100_escape_threshold: {range: [69.8, 69.905]}                 # 69.8 V captured, 69.9 V escapes
    s6_c100_permanent_capture: {chapter: 151.9, abs: 0.5, each: speeds, increasing: whirl_amplitudes}
    s6_c100_convergence: {measured: {captured: [true, false]}}
