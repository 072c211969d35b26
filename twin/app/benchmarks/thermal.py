"""Thermal and MAS figures and speeds: the numbers the thermal/MAS report quotes, recomputed.

Keys (all floats): the identified model's 78 K, sixth-cycle peak and 63 % time; the sleeve and
bare-wire models' gains and 63 % times; the MAS plateaus at 85/95 C with their wall times; the
strain-recovery 63 % times of a Joule-heated wire under the Fig 2.16 dead load (200 g); the cost of
one ``TwoLagThermal.step`` of four tendons.
"""

from __future__ import annotations

import time

import numpy as np

from twin.params import TwinParams
from twin.sma.mas import (
    PLATEAU_WINDOW,
    MasMaterial,
    MasRun,
    grain_offsets,
    loop_plateaus,
    plateau_loop,
    simulate_heated_wire,
    simulate_stress,
)
from twin.thermal import SleeveThermal, TwoLagThermal, rise_time_63_s, tendon_resistance_ohm

__all__ = ["run"]

C0 = 273.15


def _recovery(run: MasRun, key: str) -> dict[str, float]:
    """Recovered strain and, when the wire recovered, the 63 % time [s] of the recovery."""
    drop = run.strain[0] - run.strain
    out = {f"{key}_recovered_strain": float(drop[-1])}
    if drop[-1] > 1e-3:
        out[f"{key}_t63_s"] = rise_time_63_s(run.t_s, drop)
    return out


def _thermal(params: TwinParams) -> dict[str, float]:
    out: dict[str, float] = {}
    th = TwoLagThermal(params.thermal)
    th.step_duty(1.0, 1e4)
    out["thermal_full_duty_rise_k"] = float(th.rise_k[0])
    th.reset()
    peaks = []
    for _ in range(6):
        for _ in range(250):  # 5 s on at 0.30 A in 20 ms control periods
            th.step_current(0.30, 0.02)
        peaks.append(float(th.temperature_k[0]))
        th.step_current(0.0, 5.0)
    out["thermal_pulse_0p30a_peak1_k"] = peaks[0]
    out["thermal_pulse_0p30a_peak6_k"] = peaks[5]
    t = np.linspace(0.0, 150.0, 30001)
    gain = th.steady_gain_k_a2
    out["thermal_identified_t63_s"] = rise_time_63_s(t, th.step_response_k(1.0, t), gain)
    r_a = float(tendon_resistance_ohm(params))
    out["thermal_identified_gain_k_w"] = gain / r_a
    sleeve = SleeveThermal(params)
    out["thermal_sleeve_gain_k_w"] = sleeve.steady_gain_k_w
    out["thermal_sleeve_tau_slow_s"] = float(sleeve.time_constants_s[0])
    out["thermal_sleeve_tau_fast_s"] = float(sleeve.time_constants_s[1])
    out["thermal_sleeve_t63_s"] = rise_time_63_s(
        t, sleeve.step_response_k(1.0, t), sleeve.steady_gain_k_w
    )
    for h in (45.0, 110.0):
        bare = SleeveThermal(params, bare_wire=True, convection_w_m2k=h)
        out[f"thermal_bare_h{h:.0f}_gain_k_w"] = bare.steady_gain_k_w
        out[f"thermal_bare_h{h:.0f}_t63_s"] = rise_time_63_s(
            t, bare.step_response_k(1.0, t), bare.steady_gain_k_w
        )
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        th.step_duty(0.5, 0.02)
    out["thermal_step_us"] = (time.perf_counter() - t0) / n * 1e6
    return out


def _mas(params: TwinParams, quick: bool) -> dict[str, float]:
    out: dict[str, float] = {}
    mat = MasMaterial.from_params(params.sma)
    t = np.linspace(0.0, 12.0, 241)
    for temp_c in (85.0, 95.0):
        t0 = time.perf_counter()
        run = plateau_loop(mat, C0 + temp_c)  # 0 -> 6 % -> 0 in 12 s, the calibration loading
        out[f"mas_loop_{temp_c:.0f}c_s"] = time.perf_counter() - t0
        up, down = loop_plateaus(run, *PLATEAU_WINDOW)
        out[f"mas_plateau_forward_{temp_c:.0f}c_mpa"] = up / 1e6
        out[f"mas_plateau_reverse_{temp_c:.0f}c_mpa"] = down / 1e6
    t0 = time.perf_counter()
    sig = (t, np.interp(t, [0.0, 6.0, 12.0], [0.0, 320e6, 0.0]))
    simulate_stress(t, sig, C0 + 85.0, mat, offsets_pa=grain_offsets(21, 40e6))
    out["mas_loop_21_grains_s"] = time.perf_counter() - t0
    # Fig 2.16/2.17: 200 g dead load, constant current, from 297 K, detwinned M+
    load = 0.2 * 9.81 / params.tendon.area_m2
    currents = (0.25, 0.30) if quick else (0.25, 0.28, 0.30, 0.32)
    tt = np.linspace(0.0, 120.0, 1201)
    for cur in currents:
        tag = f"{cur:.2f}".replace(".", "p")
        wire = simulate_heated_wire(tt, cur, load, SleeveThermal(params, n_tendons=1), mat)
        out.update(_recovery(wire, f"mas_recovery_sleeve_{tag}a"))
        ident = TwoLagThermal(params.thermal, 1)
        temps = params.thermal.ambient_temperature_k + ident.step_response_k(cur * cur, tt)
        run = simulate_stress(tt, load, (tt, temps), mat, x0=(1.0, 0.0))
        out.update(_recovery(run, f"mas_recovery_identified_{tag}a"))
    tb = np.linspace(0.0, 20.0, 401)
    for h in (45.0, 110.0):
        bare = SleeveThermal(params, n_tendons=1, bare_wire=True, convection_w_m2k=h)
        t0 = time.perf_counter()
        wire = simulate_heated_wire(tb, 0.25, load, bare, mat)
        out[f"mas_heated_wire_run_s_h{h:.0f}"] = time.perf_counter() - t0
        out.update(_recovery(wire, f"mas_recovery_bare_h{h:.0f}_0p25a"))
    return out


def run(quick: bool = False) -> dict[str, float]:
    params = TwinParams()
    return {**_thermal(params), **_mas(params, quick)}
