"""Reports for the CLI: run plots, benchmark plots and Markdown tables.

Plots are drawn on :class:`matplotlib.figure.Figure` objects rendered by the Agg
backend, without :mod:`matplotlib.pyplot`, so nothing here changes the backend
of an interactive session. matplotlib itself is imported inside the plotting
functions: importing this module costs nothing, and the Markdown helpers work
without it.

Units are converted here, at the edge: km/h, kW, rpm, Wh/km.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

RADPS_TO_RPM = 60.0 / (2.0 * np.pi)
KPH_PER_MPS = 3.6
J_PER_WH = 3600.0

# Efficiency contour levels of the machine map.
EFFICIENCY_LEVELS = (0.70, 0.80, 0.85, 0.88, 0.90, 0.92, 0.94, 0.95, 0.96, 0.97)

# Segments of the stacked energy-breakdown bar: (breakdown key, label). Each is an
# energy sink; together with the small net terms (grade, kinetic, shift
# synchronisation) they add up to the net battery terminal energy, and the
# battery loss is on top of it, inside the cells.
BREAKDOWN_STACK = (
    ("road_rolling", "rolling resistance"),
    ("road_aero", "aerodynamic drag"),
    ("machine_loss", "machine loss"),
    ("inverter_loss", "inverter loss"),
    ("gearbox_loss", "gearbox loss"),
    ("accessories", "accessories"),
    ("hvac", "HVAC"),
    ("friction_braking", "friction braking"),
    ("battery_loss", "battery loss (cells)"),
)
NET_TERMS = ("grade_net", "kinetic_net", "shift_sync")


def new_figure(width_in: float, height_in: float):
    """A matplotlib figure of ``width_in`` x ``height_in`` inches on the Agg canvas
    (no GUI backend, constrained layout)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path) -> Path:
    """Write ``fig`` as a PNG (110 dpi) to ``path``, whose folder must exist."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    fig.savefig(path, dpi=110)
    return path


# --------------------------------------------------------------------------- one run


def machine_map_grid(machine, n_speed: int = 200, n_torque: int = 160):
    """(speed_radps, torque_nm, efficiency) over motoring and generating envelopes.

    The motoring half is :func:`evgym.physics.machine.efficiency_map`. The
    generating half uses bolt_bev_model_validated eq. 23, eta = |P_elec| / |T w|
    with P_elec = T w + P_loss, computed from
    :func:`~evgym.physics.machine.machine_loss_w` (``machine_efficiency`` returns
    0 for generating points at the time of writing). Points outside the
    envelope are NaN.
    """
    from evgym.physics.machine import efficiency_map, machine_loss_w, max_torque_nm

    ww, tt, eta_m = efficiency_map(machine, n_speed=n_speed, n_torque=n_torque)
    mech = -tt * ww  # generating: negative mechanical power
    elec = mech + machine_loss_w(machine, ww, -tt)
    eta_g = np.clip(elec / mech, 0.0, 1.0)  # both negative while the machine generates
    eta_g = np.where(tt <= max_torque_nm(machine, ww) + 1e-9, eta_g, np.nan)
    speed = np.vstack([ww[::-1], ww])
    torque = np.vstack([-tt[::-1], tt])
    eta = np.vstack([eta_g[::-1], eta_m])
    return speed, torque, eta


def plot_bev_run(sim, path: str | os.PathLike, params=None, index: int = 0) -> Path:
    """PNG of one BEV run: speed, battery power, SOC and machine operating points.

    ``sim`` is a :class:`evgym.simulate.SimResult`; ``params`` the vehicle's
    :class:`~evgym.vehicles.bev.BEVParams` (for the efficiency map; looked up
    by the vehicle name when omitted, the map is left out if that fails).
    """
    if params is None:
        try:
            from evgym.vehicles.loader import load_vehicle

            params = load_vehicle(sim.vehicle)
        except ValueError:
            params = None
    tr = sim.trace
    cyc = sim.cycle
    t_s = cyc.time_s - cyc.time_s[0]
    t_step = t_s[1:]
    summary = sim.summary(index)

    fig = new_figure(13.0, 7.5)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.15, 1.0))
    ax_v = fig.add_subplot(grid[0, 0])
    ax_p = fig.add_subplot(grid[1, 0], sharex=ax_v)
    ax_s = fig.add_subplot(grid[2, 0], sharex=ax_v)
    ax_m = fig.add_subplot(grid[:, 1])

    ax_v.plot(t_s, cyc.speed_mps * KPH_PER_MPS, color="tab:blue", lw=1.0)
    ax_v.set_ylabel("speed [km/h]")
    ax_v.set_title(f"{sim.vehicle} on {cyc.name}: {summary['wh_per_km']:.1f} Wh/km, "
                   f"{summary['battery_energy_wh'] / 1000:.2f} kWh, "
                   f"{summary['shifts']} shifts", loc="left", fontsize=10)

    p_kw = tr["batt_power_w"][:, index] / 1000.0
    ax_p.fill_between(t_step, p_kw, 0, where=p_kw >= 0, color="tab:red", alpha=0.6,
                      lw=0, label="discharge")
    ax_p.fill_between(t_step, p_kw, 0, where=p_kw < 0, color="tab:green", alpha=0.7,
                      lw=0, label="regeneration")
    unmet = tr["unmet_wheel_w"][:, index] + np.maximum(tr["unmet_batt_w"][:, index], 0)
    if np.any(unmet > 1.0):
        ax_p.plot(t_step, unmet / 1000.0, color="k", lw=0.8, label="unmet demand")
    ax_p.axhline(0.0, color="0.3", lw=0.5)
    ax_p.set_ylabel("battery power [kW]")
    ax_p.legend(loc="upper right", fontsize=8, ncol=3)

    soc = np.concatenate([[sim.initial_soc[index]], tr["soc"][:, index]])
    ax_s.plot(t_s, soc, color="tab:purple", lw=1.2)
    ax_s.set_ylabel("SOC [-]")
    ax_s.set_xlabel("time [s]")
    ax_s.set_xlim(t_s[0], t_s[-1])
    for ax in (ax_v, ax_p, ax_s):
        ax.grid(True, lw=0.3, alpha=0.6)
    for ax in (ax_v, ax_p):
        ax.tick_params(labelbottom=False)

    _machine_panel(ax_m, fig, tr, index, params)
    return save_figure(fig, path)


def _machine_panel(ax, fig, tr, index, params) -> None:
    w = tr["mot_speed_radps"][:, index]
    torque = tr["mot_torque_nm"][:, index]
    gear = tr["gear"][:, index]
    active = np.abs(torque) > 1e-6
    if params is not None:
        from evgym.physics.machine import max_torque_nm

        m = params.machine
        ws, ts, eta = machine_map_grid(m)
        cf = ax.contourf(ws * RADPS_TO_RPM, ts, eta, levels=EFFICIENCY_LEVELS + (1.0,),
                         cmap="YlGnBu", alpha=0.75, extend="min")
        cs = ax.contour(ws * RADPS_TO_RPM, ts, eta, levels=EFFICIENCY_LEVELS,
                        colors="0.35", linewidths=0.5)
        ax.clabel(cs, fmt=lambda v: f"{100 * v:.0f}%", fontsize=7, inline_spacing=2)
        fig.colorbar(cf, ax=ax, label="machine efficiency [-]", shrink=0.8, spacing="uniform")
        w_env = np.linspace(0.0, m.max_speed_radps, 300)
        t_env = max_torque_nm(m, w_env)
        ax.plot(w_env * RADPS_TO_RPM, t_env, color="k", lw=1.0)
        ax.plot(w_env * RADPS_TO_RPM, -t_env, color="k", lw=1.0)
        n_gears = params.n_gears
    else:
        n_gears = int(gear.max()) + 1
    colors = ("tab:red", "tab:orange", "tab:purple", "tab:brown")
    for g in range(n_gears):
        sel = active & (gear == g)
        if not sel.any():
            continue
        label = (f"gear {g + 1} ({sel.sum()} steps)" if n_gears > 1
                 else f"operating points ({sel.sum()} steps)")
        ax.scatter(w[sel] * RADPS_TO_RPM, torque[sel], s=6, alpha=0.6,
                   color=colors[g % len(colors)], edgecolors="none", label=label)
    ax.axhline(0.0, color="0.3", lw=0.5)
    ax.set_xlabel("machine speed [rpm]")
    ax.set_ylabel("machine torque [N m] (generating < 0)")
    ax.set_title("machine operating points over the efficiency map", loc="left", fontsize=10)
    ax.legend(loc="upper right", fontsize=8, markerscale=2.5)
    ax.set_xlim(left=0.0)


# --------------------------------------------------------------------------- one Volt run

# Colours of the Volt's operating modes (EV1, EV2, LER, FER, HER).
MODE_COLORS = ("tab:green", "yellowgreen", "tab:orange", "tab:red", "tab:purple")
# BSFC contour levels (g/kWh) of the engine map panel.
BSFC_LEVELS = (240.0, 245.0, 250.0, 260.0, 270.0, 285.0, 300.0, 330.0, 370.0, 450.0, 600.0)
# Penalty terms of the Volt summary, in plot order: (key, label).
PENALTY_STACK = (("catalyst", "catalyst heating"), ("cold_start", "cold start"),
                 ("cranking", "cranking"), ("transient", "transient"))


def mode_spans(modes: np.ndarray, t_start: np.ndarray, dt: float):
    """[(mode, start, duration)] of the runs of equal mode."""
    spans = []
    if modes.size == 0:
        return spans
    edges = np.nonzero(np.diff(modes) != 0)[0] + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [modes.size]])
    for a, b in zip(starts, ends, strict=True):
        spans.append((int(modes[a]), float(t_start[a]), float(t_start[b - 1] + dt - t_start[a])))
    return spans


def plot_volt_run(sim, path: str | os.PathLike, params=None, index: int = 0) -> Path:
    """PNG of one Volt run: mode timeline, speed, powers, coolant/catalyst temperature,
    SOC, and the engine operating points over the BSFC map.

    ``sim`` is a :class:`evgym.simulate.VoltSimResult`; ``params`` its VoltParams
    (default: the ones the result carries).
    """
    from evgym.physics import engine as eng
    from evgym.vehicles.volt import MODE_NAMES

    p = params if params is not None else sim.params
    tr = sim.trace
    cyc = sim.cycle
    t_s = cyc.time_s - cyc.time_s[0]
    t_start, t_end = t_s[:-1], t_s[1:]
    summary = sim.summary(index)
    modes = np.asarray(tr["mode"][:, index])

    fig = new_figure(14.0, 9.0)
    grid = fig.add_gridspec(5, 2, width_ratios=(1.2, 1.0), height_ratios=(0.35, 1, 1, 1, 0.9))
    ax_mode = fig.add_subplot(grid[0, 0])
    ax_v = fig.add_subplot(grid[1, 0], sharex=ax_mode)
    ax_p = fig.add_subplot(grid[2, 0], sharex=ax_mode)
    ax_t = fig.add_subplot(grid[3, 0], sharex=ax_mode)
    ax_s = fig.add_subplot(grid[4, 0], sharex=ax_mode)
    ax_e = fig.add_subplot(grid[:, 1])

    run = (f"{summary['mode'].upper()}, {'cold' if summary['cold_start'] else 'warm'} start, "
           f"{summary['ambient_c']:g} degC")
    fig.suptitle(f"{sim.vehicle} on {cyc.name} ({run}): {summary['fuel_g']:.1f} g fuel "
                 f"({summary['soc_corrected_fuel_g']:.1f} g SOC-corrected), "
                 f"{summary['engine_starts']} engine starts, {summary['mode_switches']} mode "
                 "switches", x=0.01, ha="left", fontsize=11)
    for m, name in enumerate(MODE_NAMES):
        bars = [(a, d) for mm, a, d in mode_spans(modes, t_start, sim.dt_s) if mm == m]
        label = f"{name} {summary['mode_time_s'][name]:.0f} s"
        if bars:
            ax_mode.broken_barh(bars, (0, 1), facecolors=MODE_COLORS[m], label=label)
        else:
            ax_mode.bar([0], [0], color=MODE_COLORS[m], label=label)  # legend entry only
    ax_mode.set_yticks([])
    ax_mode.set_ylim(0, 1)
    ax_mode.set_ylabel("mode")
    ax_mode.legend(loc="upper left", bbox_to_anchor=(0.0, -0.05), fontsize=7, ncol=5,
                   frameon=False)

    ax_v.plot(t_s, cyc.speed_mps * KPH_PER_MPS, color="tab:blue", lw=1.0)
    ax_v.set_ylabel("speed [km/h]")

    ax_p.plot(t_end, tr["engine_power_w"][:, index] / 1000.0, color="tab:red", lw=0.9,
              label="engine brake power")
    ax_p.plot(t_end, tr["batt_power_w"][:, index] / 1000.0, color="tab:purple", lw=0.8,
              label="battery (discharge +)")
    unmet = tr["unmet_wheel_w"][:, index] + np.maximum(tr["unmet_batt_w"][:, index], 0)
    if np.any(unmet > 1.0):
        ax_p.plot(t_end, unmet / 1000.0, color="k", lw=0.8, label="unmet demand")
    starts = np.nonzero(tr["engine_started"][:, index])[0]
    if starts.size:
        ax_p.plot(t_start[starts], np.zeros(starts.size), "v", color="k", ms=4,
                  label="engine start")
    ax_p.axhline(0.0, color="0.3", lw=0.5)
    ax_p.set_ylabel("power [kW]")
    ax_p.legend(loc="upper right", fontsize=7, ncol=2)

    ax_t.plot(t_end, tr["coolant_c"][:, index], color="tab:blue", lw=1.0, label="coolant")
    ax_t.plot(t_end, tr["catalyst_c"][:, index], color="tab:brown", lw=1.0, label="catalyst")
    if p is not None:
        ax_t.axhline(p.penalties.catalyst_light_off_c, color="tab:brown", lw=0.7, ls="--",
                     label=f"light-off {p.penalties.catalyst_light_off_c:g} degC")
        ax_t.axhline(p.penalties.cold_start_threshold_c, color="tab:blue", lw=0.7, ls=":",
                     label=f"cold-start threshold {p.penalties.cold_start_threshold_c:g} degC")
    if summary["catalyst_lightoff_s"] is not None:
        ax_t.axvline(summary["catalyst_lightoff_s"], color="0.4", lw=0.6)
    ax_t.set_ylabel("temperature [degC]")
    ax_t.legend(loc="lower right", fontsize=7, ncol=2)

    soc = np.concatenate([[sim.initial_soc[index]], tr["soc"][:, index]])
    ax_s.plot(t_s, soc, color="tab:purple", lw=1.2, label="SOC")
    if p is not None:
        ax_s.axhline(p.charge_sustaining.target_soc, color="0.4", lw=0.7, ls="--",
                     label="CS target")
    ax_s.set_ylabel("SOC [-]")
    ax_s.set_xlabel("time [s]")
    ax_s.set_xlim(t_s[0], t_s[-1])
    ax_s.legend(loc="upper right", fontsize=7)
    for ax in (ax_v, ax_p, ax_t, ax_s):
        ax.grid(True, lw=0.3, alpha=0.6)
    for ax in (ax_mode, ax_v, ax_p, ax_t):
        ax.tick_params(labelbottom=False)

    if p is not None:
        ww, tt, bsfc = eng.bsfc_map(p.engine, n_speed=120, n_torque=140)
        levels = [lv for lv in BSFC_LEVELS if lv > np.nanmin(bsfc)]
        cf = ax_e.contourf(ww * RADPS_TO_RPM, tt, np.clip(bsfc, None, levels[-1]),
                           levels=[float(np.nanmin(bsfc))] + levels, cmap="RdYlGn_r",
                           alpha=0.55)
        cs = ax_e.contour(ww * RADPS_TO_RPM, tt, bsfc, levels=levels, colors="0.35",
                          linewidths=0.5)
        ax_e.clabel(cs, fmt=lambda v: f"{v:.0f}", fontsize=7, inline_spacing=2)
        fig.colorbar(cf, ax=ax_e, label="BSFC [g/kWh]", shrink=0.8)
        w_env = np.linspace(p.engine.idle_speed_radps, p.engine.max_speed_radps, 200)
        ax_e.plot(w_env * RADPS_TO_RPM, eng.max_torque_nm(p.engine, w_env), color="k",
                  lw=1.0, label="full load")
        line = eng.optimal_operating_line(p.engine)
        ax_e.plot(line.speed_radps[1:] * RADPS_TO_RPM, line.torque_nm[1:], color="k", lw=1.0,
                  ls="--", label="optimal operating line")
    on = np.asarray(tr["engine_on"][:, index], dtype=bool)
    w_e = tr["engine_speed_radps"][:, index]
    t_e = tr["engine_torque_nm"][:, index]
    for m in range(len(MODE_NAMES)):
        sel = on & (modes == m)
        if sel.any():
            ax_e.scatter(w_e[sel] * RADPS_TO_RPM, t_e[sel], s=12, alpha=0.8,
                         color=MODE_COLORS[m], edgecolors="k", linewidths=0.3,
                         label=f"{MODE_NAMES[m]} ({sel.sum()} s)")
    ax_e.set_xlabel("engine speed [rpm]")
    ax_e.set_ylabel("engine brake torque [N m]")
    ax_e.set_title("engine operating points over the BSFC map", loc="left", fontsize=10)
    ax_e.legend(loc="lower right", fontsize=8, markerscale=2.0)
    ax_e.set_ylim(bottom=0.0)
    return save_figure(fig, path)


# --------------------------------------------------------------------------- benchmark


def plot_benchmark(rows: Sequence[dict], path: str | os.PathLike, title: str = "") -> Path:
    """PNG for one vehicle: Wh/km per cycle (one bar per agent) and the breakdown.

    ``rows`` are simulation summaries (``SimResult.summary()`` plus ``agent``)
    of one vehicle. The breakdown is stacked in Wh/km per cycle, for the first
    agent of each cycle.
    """
    cycles = list(dict.fromkeys(r["cycle"] for r in rows))
    agents = list(dict.fromkeys(r.get("agent", "") for r in rows))
    by_key = {(r["cycle"], r.get("agent", "")): r for r in rows}
    x = np.arange(len(cycles))

    fig = new_figure(12.0, 4.8)
    ax_c, ax_b = fig.subplots(1, 2, width_ratios=(1.0, 1.35))
    width = 0.8 / max(len(agents), 1)
    for i, agent in enumerate(agents):
        vals = [by_key[(c, agent)]["wh_per_km"] if (c, agent) in by_key else np.nan
                for c in cycles]
        bars = ax_c.bar(x + (i - (len(agents) - 1) / 2) * width, vals, width * 0.95,
                        label=agent or None)
        ax_c.bar_label(bars, fmt="%.1f", fontsize=8, padding=2)
    ax_c.set_xticks(x, cycles)
    ax_c.set_ylabel("battery energy [Wh/km]")
    ax_c.set_title(f"{title}: consumption per cycle", loc="left", fontsize=10)
    if any(agents):
        ax_c.legend(title="agent", fontsize=8)
    ax_c.margins(y=0.12)
    ax_c.grid(True, axis="y", lw=0.3, alpha=0.6)

    first = [by_key[(c, next(a for a in agents if (c, a) in by_key))] for c in cycles]
    bottom = np.zeros(len(cycles))
    cmap = _colormap("tab10")
    for k, (key, label) in enumerate(BREAKDOWN_STACK):
        vals = np.array([max(r["breakdown"].get(key, 0.0), 0.0) / r["distance_km"]
                         for r in first])
        if not np.any(vals > 1e-3):
            continue
        ax_b.bar(x, vals, 0.6, bottom=bottom, label=label, color=cmap(k),
                 hatch="//" if key == "battery_loss" else None, edgecolor="white", lw=0.3)
        bottom += vals
    net = [r["wh_per_km"] for r in first]
    ax_b.hlines(net, x - 0.38, x + 0.38, colors="k", lw=2, zorder=3,
                label="net battery (terminal)")
    ax_b.set_xticks(x, cycles)
    ax_b.set_ylabel("energy [Wh/km]")
    ax_b.set_title(f"{title}: where the energy goes ({agents[0] or 'default'} agent)",
                   loc="left", fontsize=10)
    handles, labels = ax_b.get_legend_handles_labels()  # top of the stack first
    ax_b.legend(handles[::-1], labels[::-1], fontsize=7, loc="center left",
                bbox_to_anchor=(1.0, 0.5))
    ax_b.grid(True, axis="y", lw=0.3, alpha=0.6)
    return save_figure(fig, path)


def plot_volt_benchmark(rows: Sequence[dict], path: str | os.PathLike,
                        title: str = "") -> Path:
    """PNG for the Volt: fuel per cycle and run (bars; SOC-corrected fuel as ticks)
    and the fuel penalties stacked per cycle and run.

    ``rows`` are Volt summaries with a ``run`` label ("CS warm", "CS cold", ...).
    """
    cycles = list(dict.fromkeys(r["cycle"] for r in rows))
    runs = list(dict.fromkeys(r.get("run", "") for r in rows))
    by_key = {(r["cycle"], r.get("run", "")): r for r in rows}
    x = np.arange(len(cycles))
    width = 0.8 / max(len(runs), 1)
    colors = ("tab:red", "tab:blue", "tab:green", "tab:orange")

    fig = new_figure(13.0, 4.8)
    ax_f, ax_p = fig.subplots(1, 2, width_ratios=(1.0, 1.2))
    for i, run in enumerate(runs):
        xs = x + (i - (len(runs) - 1) / 2) * width
        fuel = [by_key[(c, run)]["fuel_g"] if (c, run) in by_key else np.nan for c in cycles]
        # the SOC correction is a charge-sustaining figure: not drawn for CD runs
        corr = [by_key[(c, run)]["soc_corrected_fuel_g"]
                if (c, run) in by_key and by_key[(c, run)].get("mode", "cs") == "cs"
                else np.nan for c in cycles]
        bars = ax_f.bar(xs, fuel, width * 0.95, label=run or None, color=colors[i % 4],
                        alpha=0.8)
        ax_f.bar_label(bars, fmt="%.0f", fontsize=7, padding=2)
        ax_f.hlines(corr, xs - width * 0.45, xs + width * 0.45, colors="k", lw=1.5,
                    label="SOC-corrected" if i == 0 else None)
    ax_f.set_xticks(x, cycles)
    ax_f.set_ylabel("fuel [g]")
    ax_f.set_title(f"{title}: fuel per cycle", loc="left", fontsize=10)
    ax_f.legend(fontsize=8)
    ax_f.margins(y=0.12)
    ax_f.grid(True, axis="y", lw=0.3, alpha=0.6)

    pairs = [(c, r) for c in cycles for r in runs
             if (c, r) in by_key and by_key[(c, r)]["fuel_g"] > 0]
    xp = np.arange(len(pairs))
    bottoms = np.zeros(len(pairs))
    cmap = _colormap("tab10")
    for k, (key, label) in enumerate(PENALTY_STACK):
        vals = np.array([by_key[pr]["penalties_g"][key] for pr in pairs])
        ax_p.bar(xp, vals, 0.7, bottom=bottoms, label=label, color=cmap(k + 3))
        bottoms += vals
    labels = [f"{c}\n{r}" for c, r in pairs]
    ax_p.set_xticks(xp, labels, fontsize=7)
    ax_p.set_ylabel("penalty fuel [g]")
    ax_p.set_title(f"{title}: fuel penalties", loc="left", fontsize=10)
    ax_p.legend(fontsize=8)
    ax_p.grid(True, axis="y", lw=0.3, alpha=0.6)
    return save_figure(fig, path)


def _colormap(name: str):
    import matplotlib

    return matplotlib.colormaps[name]


# --------------------------------------------------------------------------- markdown


def _md_escape(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence], *,
                   left: int | None = None) -> str:
    """GitHub-flavoured Markdown table; columns whose cells all parse as numbers align right.

    ``left``: force the first ``left`` columns left-aligned (others auto).
    """
    rows = [[_md_escape(c) for c in r] for r in rows]

    def numeric(col: int) -> bool:
        if left is not None and col < left:
            return False
        vals = [r[col] for r in rows if r[col] not in ("", "-")]
        if not vals:
            return False
        try:
            [float(v) for v in vals]
        except ValueError:
            return False
        return True

    align = ["---:" if numeric(i) else ":---" for i in range(len(headers))]
    lines = ["| " + " | ".join(_md_escape(h) for h in headers) + " |",
             "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


_REPORT_TITLE = "# evgym benchmark"


def clear_previous_report(path: str | os.PathLike) -> list[Path]:
    """Remove an earlier ``evgym benchmark`` report at ``path`` and the PNGs it shows
    (the files it links inside its folder); returns what was removed. Anything else
    in the folder, and a report.md that evgym did not write, is left alone."""
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.startswith(_REPORT_TITLE):
        return []
    import re

    root = path.parent.resolve()
    removed = []
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        f = (path.parent / link).resolve()
        if f.suffix.lower() == ".png" and f.is_file() and root in f.parents:
            f.unlink()
            removed.append(f)
    path.unlink()
    return [path, *removed]


def write_benchmark_report(path: str | os.PathLike,
                           sections: Sequence[tuple[str, str, str]],
                           images: Sequence[tuple[str, str | os.PathLike]] = (),
                           title: str = "evgym benchmark",
                           command: str = "evgym benchmark") -> Path:
    """Write a Markdown report: ``sections`` of (heading, table, note), then images.

    Image paths are written relative to the report's folder; ``command`` is the
    command line that made it (with the filters it was given).
    """
    path = Path(path)
    parts = [f"# {title}", "", f"Generated by `{command}`.", ""]
    for heading, table, note in sections:
        parts += [f"## {heading}", ""]
        if note:
            parts += [note, ""]
        parts += [table, ""]
    if images:
        parts += ["## Plots", ""]
        for caption, img in images:
            rel = os.path.relpath(Path(img), path.parent)
            parts += [f"### {caption}", "", f"![{caption}]({Path(rel).as_posix()})", ""]
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
