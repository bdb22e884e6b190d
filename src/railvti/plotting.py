"""Figures of the paper's study (matplotlib, written as PNG files)."""
from __future__ import annotations

from pathlib import Path


from .quality import subsection_statistics


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path):
    tmp = path.with_name(path.stem + ".part.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    _plt().close(fig)
    return path


def figure_initialisation(path, sections, init):
    """Figures 1 and 6: measured vs back-calculated deflection and geometry; k and h.

    ``sections`` may be None (measurements not at hand): then only the back-calculated values
    of the initialised tracks in ``init`` (name -> (track, report)) are drawn.
    """
    plt = _plt()
    measured = {sec.name: sec for sec in sections} if sections else {}
    names = [sec.name for sec in sections] if sections else list(init)
    fig, ax = plt.subplots(4, len(names), figsize=(6 * len(names), 10), squeeze=False, sharex="col")
    for c, name in enumerate(names):
        track, rep = init[name]
        sec = measured.get(name)
        x = track.positions if sec is None else sec.positions
        back = dict(lw=1) if sec is None else dict(ls="none", marker=".", ms=2, label="back-calculated")
        if sec is not None:
            ax[0, c].plot(x, sec.deflection * 1e3, lw=1, label="measured")
            ax[1, c].plot(x, (sec.geometry[0] - sec.geometry[0].mean()) * 1e3, lw=1, label="measured")
            ax[0, c].legend(fontsize=8)
        ax[0, c].plot(x, rep.back_deflection * 1e3, **back)
        ax[1, c].plot(x, rep.back_geometry * 1e3, **back)
        ax[0, c].set_title(f"{name}: {'back-calculated, ' if sec is None else ''}RMSE "
                           f"{rep.deflection_rmse * 1e3:.1e} / {rep.geometry_rmse * 1e3:.1e} mm")
        ax[0, c].set_ylabel("static deflection [mm]")
        ax[1, c].set_ylabel("loaded geometry day 0 [mm]")
        ax[2, c].plot(x, track.stiffness / 1e6, lw=1)
        ax[2, c].set_ylabel("stiffness k [kN/mm]")
        ax[3, c].plot(x, track.height * 1e3, lw=1)
        ax[3, c].set_ylabel("height h [mm]")
        ax[3, c].set_xlabel("position [m]")
    return _save(fig, Path(path))


def figure_quality(path, sections, predictions, length, variants=None, title="", mapped=None):
    """Figure 2 (and 10): sigma and peak-to-peak over days, measured vs model, sub-section ranges."""
    plt = _plt()
    fig, ax = plt.subplots(2, len(sections), figsize=(6 * len(sections), 7), squeeze=False)
    for c, sec in enumerate(sections):
        days = sec.days - sec.days[0]
        if variants is None:
            z = sec.geometry - sec.geometry.mean(axis=1, keepdims=True)
            ax[0, c].plot(days, z.std(axis=1) * 1e3, "o", mfc="none", label="measured")
            ax[1, c].plot(days, (z.max(axis=1) - z.min(axis=1)) * 1e3, "o", mfc="none", label="measured")
            if sec.positions[-1] - sec.positions[0] >= length:
                sub = subsection_statistics(z, sec.spacing, length)
                ax[0, c].fill_between(days, sub.sigma_min * 1e3, sub.sigma_max * 1e3, alpha=0.2,
                                      label=f"measured, {length:g} m sub-sections")
                ax[1, c].fill_between(days, sub.peak_to_peak_min * 1e3, sub.peak_to_peak_max * 1e3, alpha=0.2)
            runs = {"model, one s": predictions[sec.name]}
            if mapped and sec.name in mapped:
                runs["model, calibrated s_i map"] = mapped[sec.name]
        else:
            runs = {name: h for (sname, name), h in variants.items() if sname == sec.name}
        for name, h in runs.items():
            l, = ax[0, c].plot(h.day, h.sigma * 1e3, "-", label=name)
            ax[1, c].plot(h.day, h.peak_to_peak * 1e3, "-", color=l.get_color())
            if "sigma_sub_min" in h:
                for v, a in (("sigma_sub", 0), ("peak_to_peak_sub", 1)):
                    ax[a, c].plot(h.day, h[v + "_min"] * 1e3, ":", color=l.get_color(), lw=1)
                    ax[a, c].plot(h.day, h[v + "_max"] * 1e3, ":", color=l.get_color(), lw=1)
        ax[0, c].set_title(f"{sec.name} {title}")
        ax[0, c].set_ylabel("sigma [mm]")
        ax[1, c].set_ylabel("peak-to-peak [mm]")
        ax[1, c].set_xlabel("days")
        ax[0, c].legend(fontsize=8)
    return _save(fig, Path(path))


def figure_forces(path, sections, first, variants=None, title=""):
    """Figure 7 (and 9/11): contact force and peak sleeper force of the first pass."""
    plt = _plt()
    fig, ax = plt.subplots(2, len(sections), figsize=(6 * len(sections), 7), squeeze=False)
    for c, sec in enumerate(sections):
        runs = {"model": first[sec.name]} if variants is None else variants[sec.name]
        for name, st in runs.items():
            res = st["pass"]
            m = res.on_section()
            ax[0, c].plot(res.position[m], res.contact_force[m] / 1e3, lw=0.6, label=name)
            ax[1, c].plot(res.sleeper_positions, res.peak_sleeper_force / 1e3, lw=0.8, label=name)
        ax[0, c].axhline(103.0, color="k", lw=0.8)
        ax[0, c].set_title(f"{sec.name} {title}")
        ax[0, c].set_ylabel("contact force [kN]")
        ax[1, c].set_ylabel("peak sleeper force [kN]")
        ax[1, c].set_xlabel("position [m]")
        ax[1, c].legend(fontsize=8)
    return _save(fig, Path(path))


def figure_geometry(path, sections, predictions, segment=120.0):
    """Figure 8: loaded geometry of a segment at day 0 and two later days."""
    plt = _plt()
    fig, ax = plt.subplots(1, len(sections), figsize=(6 * len(sections), 3.5), squeeze=False)
    for c, sec in enumerate(sections):
        h = predictions[sec.name]
        sel = h.position.values <= h.position.values[0] + segment
        days = h.day.values
        picks = sorted({days[0], days[int(round(0.72 * (len(days) - 1)))], days[-1]})
        for d in picks:
            ax[0, c].plot(h.position[sel], h.loaded_geometry.sel(day=d)[sel] * 1e3, lw=1, label=f"day {d:g}")
        ax[0, c].set_title(sec.name)
        ax[0, c].set_xlabel("position [m]")
        ax[0, c].set_ylabel("loaded geometry [mm]")
        ax[0, c].legend(fontsize=8)
    return _save(fig, Path(path))


def paper_figures(out, sections, init, predictions, first, evol3, evol4, forces3, forces4, length,
                  mapped=None):
    out = Path(out)
    files = [figure_initialisation(out / "fig01_06_initialisation.png", sections, init),
             figure_quality(out / "fig02_quality.png", sections, predictions, length, mapped=mapped),
             figure_forces(out / "fig07_forces.png", sections, first),
             figure_geometry(out / "fig08_geometry.png", sections, predictions),
             figure_forces(out / "fig09_rail_forces.png", sections, first, forces3, "rails"),
             figure_forces(out / "fig11_vehicle_forces.png", sections, first, forces4, "vehicles"),
             figure_quality(out / "fig10_top_rails.png", sections, predictions, length, evol3, "rails"),
             figure_quality(out / "fig10_bottom_vehicles.png", sections, predictions, length, evol4, "vehicles")]
    return files
