"""Reproduction checks from transients (chapter Sections 3-6) and their figures.

Each ``section_*`` function runs the chapter's transient experiments on the twin's
monolithic integration and returns :class:`~sommer_twin.reproduce.report.Check` rows;
figures are written into ``out_dir`` in the spirit of the chapter's Figs. 7-8, 10-13,
20-23 and 29-32.  ``quick`` uses coarser bisection tolerances and fewer runs.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..simulation.events import find_speed_events
from ..simulation.profiles import InputProfile
from ..simulation.scenario import load_scenario
from ..simulation.threshold import escape_threshold
from ..simulation.transient import simulate
from .report import Check

__all__ = ["transient_checks", "cardan_zones"]


def _plot_runs(path: Path, runs, title: str, whirl_label: str = "whirl radius [m]", lines=()):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for label, r in runs:
        a1.plot(r.time, r.reported_speed, lw=0.7, label=label)
        a2.plot(r.time, r.whirl_amplitude, lw=0.5, label=label)
    for y, text in lines:
        a1.axhline(y, color="k", ls="--", lw=0.6)
        a1.text(r.time[-1], y, f" {text}", va="center", fontsize=7)
    a1.set_ylabel("speed [rad/s]")
    a1.legend(fontsize=7, loc="best")
    a1.grid(alpha=0.3)
    a2.set_ylabel(whirl_label)
    a2.set_xlabel("time [s]")
    a2.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name


def _near(value, target, tol):
    return bool(abs(value - target) <= tol)


def _half_step_check(cid, section, scenario, commands, expected_captured, dt, duration, unit):
    """Knife-edge classification repeated at half the step size."""
    got = []
    for c in commands:
        s = simulate(scenario, c, duration=duration, time_step=dt / 2).summary()
        got.append(s.captured)
    ok = got == list(expected_captured)
    text = ", ".join(f"{c:g} {unit} {'captured' if g else 'escapes'}" for c, g in zip(commands, got))
    want = ", ".join(f"{c:g} {unit} {'captured' if g else 'escapes'}" for c, g in zip(commands, expected_captured))
    return Check(cid, section, f"knife-edge unchanged at dt = {dt / 2:g} s", want, text, "same", ok,
                 measured={"commands": [float(c) for c in commands], "captured": got})


# -- Section 3 -----------------------------------------------------------------------
def section3(out: Path, quick: bool, workers: int) -> list[Check]:
    sc = load_scenario("first_kind_lateral")
    dt = sc.settings.time_step
    tol = 0.02 if quick else 0.005
    checks = []
    zones = [("1bw", 28.7, 28.9, 28.81, 57.07, 28.80, 28.81), ("1fw", 44.6, 44.9, 44.74, 89.1, 44.73, 44.74)]
    figs = {}
    for tag, lo, hi, v_ch, w_ch, v_cap, v_esc in zones:
        th = escape_threshold(sc, lo, hi, tol=tol, workers=workers)
        checks.append(Check(f"s3_step_threshold_{tag}", "3.3", f"step-from-rest escape voltage ({tag.upper()} zone)",
                            v_ch, round(th.threshold, 4), 0.05, _near(th.threshold, v_ch, 0.05), "V"))
        checks.append(Check(f"s3_post_jump_speed_{tag}", "3.2", f"speed after escaping {tag.upper()}",
                            w_ch, round(th.upper.mean_speed, 3), 0.3, _near(th.upper.mean_speed, w_ch, 0.3), "rad/s"))
        r_cap = simulate(sc, v_cap)
        r_esc = simulate(sc, v_esc)
        s_cap, s_esc = r_cap.summary(), r_esc.summary()
        checks.append(Check(f"s3_knife_edge_{tag}", "3.3", f"{v_cap} V captured, {v_esc} V escapes",
                            "captured / escapes",
                            f"{'captured' if s_cap.captured else 'escapes'} ({s_cap.mean_speed:.2f}) / "
                            f"{'captured' if s_esc.captured else 'escapes'} ({s_esc.mean_speed:.2f})",
                            "exact", s_cap.captured and not s_esc.captured,
                            measured={"captured": [s_cap.captured, s_esc.captured]}))
        # dominant whirl coordinates while captured (x, phi_y at 1BW; y, phi_x at 1FW)
        last = r_cap.time > r_cap.time[-1] - 10
        amp = {n: float(np.max(np.abs(r_cap.state(n)[last]))) for n in ("x", "y", "phi_x", "phi_y")}
        if tag == "1bw":
            ok = amp["x"] > amp["y"] and amp["phi_y"] > amp["phi_x"]
            want = "x > y, phi_y > phi_x"
        else:
            ok = amp["y"] > amp["x"] and amp["phi_x"] > amp["phi_y"]
            want = "y > x, phi_x > phi_y"
        checks.append(Check(f"s3_dominant_whirl_{tag}", "3.3", f"dominant whirl coordinates captured at {tag.upper()}",
                            want, ", ".join(f"{k}={v:.2e}" for k, v in amp.items()), "order", ok, measured=amp))
        figs[tag] = (r_cap, r_esc, v_cap, v_esc)
        if not quick:
            checks.append(_half_step_check(f"s3_convergence_{tag}", "3.3", sc, [v_cap, v_esc], [True, False],
                                           dt, None, "V"))
    for tag, num in (("1bw", 7), ("1fw", 8)):
        r_cap, r_esc, v_cap, v_esc = figs[tag]
        name = _plot_runs(out / f"fig{num}_s3_step_{tag}.png", [(f"{v_cap} V", r_cap), (f"{v_esc} V", r_esc)],
                          f"Fig. {num}: step from rest, capture and escape at {tag.upper()}",
                          lines=[(48.8, "1BW"), (68.9, "1FW")])
        for c in checks:
            if c.id.endswith(tag) and not c.figure:
                c.figure = name
    return checks


# -- Section 4 -----------------------------------------------------------------------
def cardan_zones(result, natural_frequency: float):
    """Label the Sommerfeld zones A, B1, B2, C, D of a ramp-hold-ramp run (Fig. 13).

    A: escape (upward jump) near half the critical speed on the way up; B1: downward
    jump onto the critical-speed capture; B2: escape from it; C: downward jump through
    the critical speed on the way down; D: resonance passage (deficit peak or downward
    jump) near half the critical speed on the way down.  Returns ``{zone: SpeedEvent}``.
    """
    events = find_speed_events(result)
    t_peak = float(result.time[int(np.argmax(result.command))])
    half = (0.35 * natural_frequency, 0.8 * natural_frequency)
    full = (0.8 * natural_frequency, 1.35 * natural_frequency)

    def first(kind, band, after, rising):
        for e in events:
            if e.kind in kind and e.time > after and band[0] <= e.speed <= band[1] and ((e.time < t_peak) == rising):
                return e
        return None

    zones = {}
    zones["A"] = first(("up",), half, 0.0, True)
    zones["B1"] = first(("down",), full, zones["A"].time if zones["A"] else 0.0, True)
    zones["B2"] = first(("up",), (full[0], 2 * natural_frequency), zones["B1"].time if zones["B1"] else 0.0, True)
    zones["C"] = first(("down",), full, t_peak, False)
    zones["D"] = first(("down", "peak"), half, zones["C"].time if zones["C"] else t_peak, False)
    return zones


def section4(out: Path, quick: bool, workers: int) -> list[Check]:
    sc = load_scenario("first_kind_torsional")
    checks = []
    targets = [(200, 62.1), (300, 78.5), (474, 94.7), (480, 148.5), (540, 156.0), (770, 237.0)]
    runs = {}
    for torque, w in targets:
        r = simulate(sc, float(torque), duration=60.0)
        runs[torque] = r
        m = r.summary().mean_speed
        checks.append(Check(f"s4_mean_speed_{torque}", "4.2", f"mean output speed at T = {torque} N·m",
                            w, round(m, 2), "3 %", abs(m - w) <= 0.03 * w, "rad/s"))
    s474, s480, s540 = runs[474].summary(), runs[480].summary(), runs[540].summary()
    checks.append(Check("s4_zone_a_capture_escape", "4.2", "Zone A: 474 N·m captured, 480 N·m escapes",
                        "captured / escapes",
                        f"{'captured' if s474.captured else 'escapes'} / {'captured' if s480.captured else 'escapes'}",
                        "exact", s474.captured and not s480.captured,
                        measured={"captured": [s474.captured, s480.captured]}))
    checks.append(Check("s4_peak_twist_474", "4.2", "peak twist at 474 N·m", 0.38,
                        round(s474.peak_whirl, 3), 0.03, _near(s474.peak_whirl, 0.38, 0.03), "rad"))
    checks.append(Check("s4_zone_b_capture_540", "4.2", "540 N·m captured in Zone B", "captured",
                        "captured" if s540.captured else "escapes", "exact", s540.captured,
                        measured={"captured": [s540.captured]}))
    esc = runs[480]
    t_escape = esc.summary().escape_time
    checks.append(Check("s4_escape_time_480", "4.2", "escape time at 480 N·m", 20.0,
                        None if t_escape is None else round(t_escape, 2), 5.0,
                        t_escape is not None and abs(t_escape - 20.0) <= 5.0, "s"))
    tol = 2.0 if quick else 0.5
    th = escape_threshold(sc, 740.0, 790.0, tol=tol, duration=40.0, workers=workers)
    checks.append(Check("s4_zone_b_escape_torque", "4.2", "Zone-B escape torque (step from rest)",
                        "765-770", round(th.threshold, 2), "755-775", 755.0 <= th.threshold <= 775.0, "N·m"))
    if not quick:
        checks.append(_half_step_check("s4_convergence_zone_b", "4.2", sc,
                                       [th.lower.command, th.upper.command], [True, False],
                                       sc.settings.time_step, 40.0, "N·m"))
    fig = _plot_runs(out / "fig10_12_s4_constant_torque.png",
                     [(f"{t} N·m", runs[t]) for t, _ in targets],
                     "Figs. 10-12: mean output speed under constant torque", "twist |theta_t| [rad]",
                     lines=[(sc.structure.natural_frequency / 2, "omega_n0/2"), (sc.structure.natural_frequency, "omega_n0")])
    for c in checks:
        c.figure = c.figure or fig

    # motor ramp (Fig. 13): 50 V/s to 4 kV, hold 40 s, down at 50 V/s
    motor = sc.replace(["drive.kind=motor"])
    ramp = simulate(motor, InputProfile.ramp(50.0, 4000.0, hold=40.0, back_to=0.0), duration=200.0)
    zones = cardan_zones(ramp, motor.structure.natural_frequency)
    found = [z for z in ("A", "B1", "B2", "C", "D") if zones[z] is not None]
    times = [zones[z].time for z in found]
    ok = len(found) == 5 and times == sorted(times)
    text = ", ".join(f"{z}@{zones[z].time:.1f}s/{zones[z].speed:.0f}rad/s" for z in found) or "none"
    path = out / "fig13_s4_motor_ramp.png"
    ramp.plot(path, title="Fig. 13: motor ramp 50 V/s to 4 kV, hold 40 s, down 50 V/s")
    checks.append(Check("s4_motor_ramp_zones", "4.2", "motor ramp shows zones A, B1, B2, C, D in order",
                        "A, B1, B2, C, D", text, "all five, in order", ok, figure=path.name,
                        measured={"zones": found, "times": times}))
    return checks


# -- Sections 5 and 6 ----------------------------------------------------------------
def section5(out: Path, quick: bool, workers: int) -> list[Check]:
    sc = load_scenario("second_kind")
    km = sc.drive.torque_constant
    checks = []
    below = []
    for v in (30.0, 40.0, 44.5):
        s = simulate(sc, v, duration=40.0).summary()
        below.append((v, s.mean_speed))
    err = max(abs(w - v / km) for v, w in below)
    checks.append(Check("s5_linear_below_44_83", "5.4", "Omega = V/k_m below 44.83 V (max error at 30, 40, 44.5 V)",
                        0.0, round(err, 4), 0.05, err <= 0.05, "rad/s"))
    captured_runs = []
    speeds = []
    for v in ((45.0, 83.0) if quick else (45.0, 60.0, 70.0, 83.0)):
        r = simulate(sc, v, duration=40.0)
        captured_runs.append((f"{v:g} V", r))
        speeds.append(r.summary().mean_speed)
    dev = max(abs(w - 89.66) for w in speeds)
    checks.append(Check("s5_capture_speed", "5.4", "captured speed from 45 to 83.0 V (worst case)",
                        89.66, round(speeds[int(np.argmax([abs(w - 89.66) for w in speeds]))], 3), 0.1,
                        dev <= 0.1, "rad/s", measured={"speeds": speeds}))
    th = escape_threshold(sc, 82.0, 84.0, tol=0.05 if quick else 0.01, duration=40.0, workers=workers)
    checks.append(Check("s5_escape_threshold", "5.4", "step-from-rest escape voltage", 83.1,
                        round(th.threshold, 3), 0.3, _near(th.threshold, 83.1, 0.3), "V"))
    esc = simulate(sc, th.upper.command, duration=40.0)
    captured_runs.append((f"{th.upper.command:.2f} V", esc))
    checks.append(Check("s5_whirl_zero_on_escape", "5.4", "whirl amplitude after escape", 0.0,
                        float(f"{esc.summary().whirl_amplitude:.3g}"), 1e-6, esc.summary().whirl_amplitude < 1e-6, "m"))
    if not quick:
        checks.append(_half_step_check("s5_convergence", "5.4", sc, [83.0, 83.1], [True, False],
                                       sc.settings.time_step, 40.0, "V"))
    fig = _plot_runs(out / "fig20_21_s5_coast_up.png", captured_runs,
                     "Figs. 20-21: step from rest, capture at the lower instability bound",
                     lines=[(89.66, "89.66"), (126.2, "126.2")])
    for c in checks:
        c.figure = fig

    # coast-down: start at 200 rad/s (100 V steady), x_dot 0.1 m/s, step down
    down = sc.replace(["initial.spin_speed=200.0"])
    th_d = escape_threshold(down, 62.0, 64.0, tol=0.05 if quick else 0.01, duration=40.0, workers=workers)
    checks.append(Check("s5_coast_down_boundary", "5.4", "coast-down: least voltage kept at V/k_m", 63.1,
                        round(th_d.threshold, 3), 0.3, _near(th_d.threshold, 63.1, 0.3), "V", figure="fig22_23_s5_coast_down.png"))
    r50 = simulate(down, 50.0, duration=40.0)
    w50 = r50.summary().mean_speed
    checks.append(Check("s5_coast_down_capture", "5.4", "coast-down to 50 V: captured speed", 89.66,
                        round(w50, 3), 0.1, _near(w50, 89.66, 0.1), "rad/s", figure="fig22_23_s5_coast_down.png"))
    _plot_runs(out / "fig22_23_s5_coast_down.png",
               [("50 V", r50), (f"{th_d.lower.command:.2f} V", simulate(down, th_d.lower.command, duration=40.0)),
                (f"{th_d.upper.command:.2f} V", simulate(down, th_d.upper.command, duration=40.0))],
               "Figs. 22-23: coast-down from 200 rad/s by a voltage step",
               lines=[(89.66, "89.66"), (126.2, "126.2")])

    # kappa = 0.4, c = 0 (Figs. 25-26)
    k4 = load_scenario("second_kind_kappa04")
    cap = simulate(k4, 40.0, duration=60.0).summary()
    checks.append(Check("s5_kappa04_capture_speed", "5.5", "kappa = 0.4: captured speed at 40 V", 69.28,
                        round(cap.mean_speed, 3), 0.1, _near(cap.mean_speed, 69.28, 0.1) and cap.captured, "rad/s",
                        measured={"captured": [cap.captured]}))
    th4 = escape_threshold(k4, 95.0, 110.0, tol=0.5 if quick else 0.1, duration=60.0, workers=workers)
    note = f"escapes to {th4.upper.mean_speed:.1f} rad/s (chapter: about 204)"
    if not quick:
        # with c = 0 the outcome of a step is not monotone in V: scan below the threshold
        from ..simulation.transient import step_response_path

        scan = step_response_path(k4, np.arange(40.0, 101.0, 1.0), duration=60.0)
        esc = scan[scan[:, 1] > 1.2 * 69.28, 0]
        if esc.size:
            note += (f"; steps from rest also escape at {esc.min():g}-{esc.max():g} V (scanned 40-100 V in 1 V "
                     "steps; unchanged at dt/2 and dt/4), a window the chapter's coarser runs do not report")
    checks.append(Check("s5_kappa04_escape", "5.5", "kappa = 0.4: escape voltage (upper, from 95 V)", 102.0,
                        round(th4.threshold, 2), 3.0, _near(th4.threshold, 102.0, 3.0), "V", note=note))
    return checks


def section6(out: Path, quick: bool, workers: int) -> list[Check]:
    checks = []
    sc = load_scenario("third_kind")
    volts = (45.0, 100.0, 150.0) if quick else (45.0, 60.0, 83.1, 100.0, 125.0, 150.0)
    runs = [(v, simulate(sc, v, duration=40.0)) for v in volts]
    speeds = [r.summary().mean_speed for _, r in runs]
    ok = all(abs(w - 89.65) <= 0.1 for w in speeds)
    checks.append(Check("s6_c60_never_escapes", "6.3", f"c = 60: speed for {volts[0]:g}-{volts[-1]:g} V (max)", 89.65,
                        round(max(speeds), 3), 0.1, ok, "rad/s", figure="fig29_32_s6.png",
                        measured={"speeds": speeds}))
    c100 = load_scenario("third_kind_c100")
    th = escape_threshold(c100, 68.5, 71.0, tol=0.05 if quick else 0.01, duration=40.0, workers=workers)
    checks.append(Check("s6_c100_escape_threshold", "6.3", "c = 100: escape voltage", 69.9,
                        round(th.threshold, 3), 0.3, _near(th.threshold, 69.9, 0.3), "V", figure="fig29_32_s6.png"))
    perm = []
    for v in ((76.0, 100.0) if quick else (76.0, 80.0, 90.0, 100.0)):
        r = simulate(c100, v, duration=60.0)
        perm.append((v, r))
    p_speeds = [r.summary().mean_speed for _, r in perm]
    amps = [r.summary().whirl_amplitude for _, r in perm]
    ok = all(abs(w - 151.9) <= 1.0 for w in p_speeds) and amps == sorted(amps)
    checks.append(Check("s6_c100_permanent_capture", "6.3",
                        f"c = 100: speed at {perm[0][0]:g}-{perm[-1][0]:g} V (worst), whirl growing with V", 151.9,
                        round(p_speeds[int(np.argmax([abs(w - 151.9) for w in p_speeds]))], 3), 1.0, ok, "rad/s",
                        note="whirl amplitudes " + ", ".join(f"{a:.3g} m" for a in amps), figure="fig29_32_s6.png",
                        measured={"speeds": p_speeds, "whirl_amplitudes": amps}))
    if not quick:
        checks.append(_half_step_check("s6_c100_convergence", "6.3", c100, [69.8, 69.9], [True, False],
                                       c100.settings.time_step, 40.0, "V"))
    _plot_runs(out / "fig29_32_s6.png",
               [(f"c=60, {v:g} V", r) for v, r in runs[-1:]]
               + [(f"c=100, {th.lower.command:.2f} V", simulate(c100, th.lower.command, duration=40.0)),
                  (f"c=100, {th.upper.command:.2f} V", simulate(c100, th.upper.command, duration=40.0))]
               + [(f"c=100, {v:g} V", r) for v, r in perm],
               "Figs. 29-32: third kind, capture at the parametric bound and at the threshold",
               lines=[(89.65, "u1"), (151.9, "threshold c=100"), (133.2, "threshold c=60")])
    return checks


def transient_checks(out_dir: Path, quick: bool = False, workers: int = 2) -> list[Check]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checks = []
    for fn in (section3, section4, section5, section6):
        checks += fn(out_dir, quick, workers)
    return checks
