"""The scenarios ``dem-jax run`` knows: each a settings dataclass with its TOML keys, and the
steps of :class:`dem_jax.scenarios.runner.Scenario` (prepare, plan, outcomes, figures) written with the
scenario module's own functions.

    from dem_jax.scenarios.catalog import SCENARIOS
    from dem_jax.scenarios.runner import run_scenario
    spec = SCENARIOS["tumbler"]
    run_scenario(spec, spec.quick(), "results/tumbler-run", members=2)

Outcomes (outcomes.json, per member):
- ball-mill: ``power`` [W/m] and ``torque`` [N m/m] over the measured revolutions, ``fill``
  (also in 3-D, ``--dim 3``: per metre of a periodic slice of spheres, with ``n_balls``).
- tumbler: the centroid fit's ``gamma`` [1/rev] and ``period`` [rev], the final ``mixing`` index.
- hopper: ``steady_rate`` [kg/s per m], the mass ``crossed`` and ``lost_above`` each line [kg/m],
  ``discharged`` [kg/m], ``wall_share`` of the bed's weight the walls carry, ``bulk_density``
  (in 3-D, ``--dim 3``: ``steady_rate``, ``discharged`` and ``bulk_density`` of a periodic
  slice of spheres, per metre of slot, with ``n_spheres``).
- shear-tester: ``nu`` per load state, beside the ``loads`` [N] (also in 3-D, ``--dim 3``:
  the cell of spheres).
- cutter: the sample's ``score`` (100 x its mass-weighted mean size over the stream's),
  ``sampled`` and ``unresolved`` particle counts.
- shaken-box: the ``separation_rate`` [1/s] of the signed separation (its start and end values),
  the segregation index at the start and the end.
- conveyor: the separation's rate per metre travelled, its start and end, the index, the
  strongest fluctuation's ``period`` [s], the bed's mean ``speed`` [m/s].
- centrifugal-mill: the ``steadiness`` of the charge's profile in the arm frame (0: fixed),
  ``torque`` [N m/m] and ``power`` [W/m] over the measured revolutions.
- dragline: the ``drag_coefficient`` [1/s], ``peak_drag`` / W, ``final_mass`` / bucket mass,
  ``final_load`` / W and the largest pitch [deg] (:func:`dragline.headline`).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from .. import plot
from ..measure import fits
from ..simulate import start_state
from . import ball_mill as bm
from . import ball_mill_3d as bm3
from . import centrifugal_mill as cm
from . import conveyor as cv
from . import cutter as ct
from . import dragline as dg
from . import hopper as hp
from . import hopper_3d as hp3
from . import shear_cell_3d as sc
from . import shear_tester as st
from . import tumbler as tb
from . import vibration_segregation as vs
from .runner import Plan

# ---- ball mill -----------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _tumbler_observe(tumbler: tb.Tumbler):
    return tb.make_observe(tumbler)  # one function per tumbler: its compiled program is reused


@functools.lru_cache(maxsize=None)
def _hopper_observe(hopper: hp.SlotHopper):
    return hp.make_observe(hopper)


@functools.lru_cache(maxsize=None)
def _box_observe(box: vs.ShakenBox):
    return vs.make_observe(box)


@functools.lru_cache(maxsize=None)
def _conveyor_observe(conveyor: cv.Conveyor):
    return cv.make_observe(conveyor)


@functools.lru_cache(maxsize=None)
def _cutter_observe(cutter: ct.Cutter, config):
    return ct.make_observe(cutter, config)


class _Base:
    """Defaults of :class:`dem_jax.scenarios.runner.Scenario`: no extension, figures of the records."""

    def extend(self, settings, records: dict, steps_done: int) -> int:
        return 0

    def _series(self, members: list, folder: Path, name: str, keys: dict, x, xlabel: str, title: str,
                color: bool = False) -> list:
        """The figure ``name`` of the records ``keys`` ({record: label}) of every member against
        ``x``, and the first member's final state (coloured by material with ``color``)."""
        series = {f"{label}, member {i}": m["records"][k] for i, m in enumerate(members) for k, label in keys.items()}
        plot.save(plot.plot_series(x, series, xlabel=xlabel, title=title), folder / name)
        final = members[0]["final"].particles
        return [folder / name, self._snapshot(members[0], folder, color=final.material if color else None)]

    def _snapshot(self, member: dict, folder: Path, name: str = "snapshot.png", color=None) -> Path:
        s = member["final"]
        p = s.particles
        shapes = None if p.shape == "disc" else (p.semi_axes, p.sharpness, p.angle)
        fig = plot.plot_snapshot(p.pos, p.radius, color, s.walls, p.active, title=f"{self.name}: the final state",
                                 shapes=shapes)
        plot.save(fig, folder / name)
        return folder / name


class BallMillRun(_Base):
    name, settings, summary = "ball-mill", bm.MillRun, "power draw of a ball mill with lifters (seed, section 9)"
    schema = bm.MILL_FILE

    def quick(self):
        small = bm.BallMill(diameter=0.5, lifters=8, lifter_height=0.03, lifter_width=0.04, fill=0.3,
                            sizes=((0.04, 0.5), (0.03, 0.5)), kn=1e6, spin_up=0.25, measure=0.25, settle_steps=30_000)
        return bm.MillRun(mill=small)

    def prepare(self, s: bm.MillRun, key, progress: bool):
        bed, _ = bm.prepare(s.mill, key, progress)
        params = bm.mill_params(s.mill)
        state, config = start_state(bed, params, bm.config(s.mill, bed), bm.shell(s.mill), bm.mill_bodies(s.mill, s.speed),
                                    grow=True, max_overlap=0.2)
        return state, params, config

    def plan(self, s: bm.MillRun, state, config) -> Plan:
        n = s.mill.steps(s.speed, s.mill.spin_up) + s.mill.steps(s.speed, s.mill.measure)
        return Plan(n, bm.mill_observe, s.mill.record_every, max_overlap=0.2)

    def outcomes(self, s: bm.MillRun, start, final, records, config) -> dict:
        k = s.mill.steps(s.speed, s.mill.spin_up) // s.mill.record_every
        return {"power": float(records["power"][k:].mean()), "torque": float(records["torque"][k:].mean()),
                "fill": bm.bed_fill(s.mill, start.particles), "n_balls": int(start.particles.n)}

    def figures(self, s: bm.MillRun, members: list, folder: Path) -> list:
        revolutions = members[0]["records"]["time"] * abs(s.mill.omega(s.speed)) / (2 * math.pi)
        return self._series(members, folder, "power.png", {"power": "power [W/m]"}, revolutions, "revolutions",
                            f"ball mill at {s.speed:g} of critical")


class BallMill3DRun(BallMillRun):
    """The periodic 3-D slice of the mill (:mod:`dem_jax.scenarios.ball_mill_3d`): the same
    outcomes per metre of mill; ``dem-jax run ball-mill --dim 3``."""

    settings, summary = bm3.Mill3DRun, "power draw of a slice of a ball mill of spheres with lifters (3-D)"
    schema = bm3.MILL_3D_FILE

    def quick(self):
        return bm3.Mill3DRun(mill=bm3.small_mill())

    def prepare(self, s: bm3.Mill3DRun, key, progress: bool):
        bed, _ = bm3.prepare(s.mill, key, progress)
        params = bm3.mill_params(s.mill)
        state, config = start_state(bed, params, bm3.config(s.mill, bed), bm3.shell(s.mill),
                                    bm3.mill_bodies(s.mill, s.speed), grow=True, max_overlap=0.2)
        return state, params, config

    def outcomes(self, s: bm3.Mill3DRun, start, final, records, config) -> dict:
        k = s.mill.steps(s.speed, s.mill.spin_up) // s.mill.record_every
        return {"power": float(records["power"][k:].mean()) / s.mill.length,
                "torque": float(records["torque"][k:].mean()) / s.mill.length,
                "fill": bm3.bed_fill(s.mill, start.particles), "n_balls": int(start.particles.n)}

    def figures(self, s: bm3.Mill3DRun, members: list, folder: Path) -> list:
        revolutions = members[0]["records"]["time"] * abs(s.mill.omega(s.speed)) / (2 * math.pi)
        series = {f"power [W per slice], member {i}": m["records"]["power"] for i, m in enumerate(members)}
        plot.save(plot.plot_series(revolutions, series, xlabel="revolutions",
                                   title=f"3-D ball mill slice at {s.speed:g} of critical"), folder / "power.png")
        final = members[0]["final"]
        p = final.particles
        speed = np.linalg.norm(np.asarray(p.vel), axis=1)
        plot.save(plot.plot_section_3d(p.pos, p.radius, final.walls, speed, "speed [m/s]",
                                       "3-D ball mill slice, seen along its axis: the final state"), folder / "snapshot.png")
        return [folder / "power.png", folder / "snapshot.png"]


# ---- tumbler -------------------------------------------------------------------------------

class TumblerRun(_Base):
    name, settings, summary = "tumbler", tb.Tumbler, "mixing of two colours in a rotating drum (seed, section 10)"
    schema = tb.TUMBLER_FILE

    def quick(self):
        return tb.Tumbler.scaled(diameter=0.05, d_mean=0.8e-3, revolutions=0.5, settle_steps=60_000)

    def prepare(self, s: tb.Tumbler, key, progress: bool):
        bed, cfg = tb.prepare(s, key, progress)
        params = tb.tumbler_params(s)
        state, config = start_state(bed, params, cfg, tb._shell(s), tb.tumbler_bodies(s), grow=True, max_overlap=0.2)
        return state, params, config

    def plan(self, s: tb.Tumbler, state, config) -> Plan:
        return Plan(s.n_steps, _tumbler_observe(s), s.record_every, max_overlap=0.2)

    def outcomes(self, s: tb.Tumbler, start, final, records, config) -> dict:
        t = tb.times(s)
        fit = fits.fit_decaying_sinusoid(t, records["centroid"], steps=60)
        return {"gamma": float(fit["gamma"]), "period": float(fit["period"]), "mixing": float(records["mixing"][-1]),
                "n_discs": int(start.particles.n)}

    def figures(self, s: tb.Tumbler, members: list, folder: Path) -> list:
        return self._series(members, folder, "mixing.png", {"centroid": "centroid", "mixing": "mixing index"},
                            tb.times(s), "revolutions", "tumbler: colour centroid and mixing", color=True)


# ---- slot hopper ---------------------------------------------------------------------------

class HopperRun(_Base):
    name, settings, summary = "hopper", hp.SlotHopper, "discharge of a slot hopper through sample lines (seed, section 11)"
    schema = hp.HOPPER_FILE

    def quick(self):
        return hp.SlotHopper.small()

    def prepare(self, s: hp.SlotHopper, key, progress: bool):
        bed = hp.fill(s, key, progress)
        params = hp.hopper_params(s, dtype=bed.pos.dtype)
        state, config = start_state(bed, params, hp.config_for(s, bed), hp.hopper_walls(s, dtype=bed.pos.dtype),
                                    grow=True, max_overlap=0.15)
        return state, params, config

    def plan(self, s: hp.SlotHopper, state, config) -> Plan:
        return Plan(s.n_steps, _hopper_observe(s), s.record_every, max_overlap=0.15)

    def _analysis(self, s: hp.SlotHopper, start, records) -> tuple[dict, dict]:
        out = {"t": records["time"], "records": records, "mass": np.asarray(start.particles.mass),
               "pos0": np.asarray(start.particles.pos)}
        return out, hp.analyse(s, out)

    def outcomes(self, s: hp.SlotHopper, start, final, records, config) -> dict:
        out, a = self._analysis(s, start, records)
        pos, mass = records["pos"], out["mass"]
        inside = (pos[:, :, 1] > 0) @ mass
        share = -records["wall_force"][:, :, 1].sum(axis=1) / (hp.G * np.maximum(inside, 1e-30))
        return {"steady_rate": hp.steady_rate(out["t"], a["discharged"], mass.sum()),
                "heights": [float(y) for y in s.heights], "crossed": a["crossed"].tolist(),
                "lost_above": a["lost_above"].tolist(), "discharged": float(a["discharged"][-1]),
                "wall_share": float(np.mean(share[inside > 0.5 * inside[0]])), "bulk_density": a["bulk_density"],
                "n_discs": int(start.particles.n)}

    def figures(self, s: hp.SlotHopper, members: list, folder: Path) -> list:
        _, a = self._analysis(s, members[0]["start"], members[0]["records"])
        fig = plot.plot_lines(a["t"], a["band_speed"], a["crossing_rate"], [f"y = {y:.3g} m" for y in s.heights])
        plot.save(fig, folder / "lines.png")
        return [folder / "lines.png", self._snapshot(members[0], folder)]


class Hopper3DRun(_Base):
    """The periodic 3-D slice of a slot hopper (:mod:`dem_jax.scenarios.hopper_3d`); ``dem-jax
    run hopper --dim 3``."""

    name, settings, summary = "hopper", hp3.SlotHopper3D, "discharge of a slice of a slot hopper of spheres (3-D)"
    schema = hp3.HOPPER_3D_FILE

    def quick(self):
        return hp3.SlotHopper3D.small()

    def prepare(self, s: hp3.SlotHopper3D, key, progress: bool):
        bed = hp3.fill(s, key, progress)
        params = hp3.hopper_params(s, dtype=bed.pos.dtype)
        state, config = start_state(bed, params, hp3.config_for(s, bed), hp3.hopper_walls(s, dtype=bed.pos.dtype),
                                    grow=True, max_overlap=0.15)
        return state, params, config

    def plan(self, s: hp3.SlotHopper3D, state, config) -> Plan:
        return Plan(s.n_steps, hp3.discharged_observe, s.record_every, max_overlap=0.15)

    def outcomes(self, s: hp3.SlotHopper3D, start, final, records, config) -> dict:
        return hp3.outcomes(s, start, records)

    def figures(self, s: hp3.SlotHopper3D, members: list, folder: Path) -> list:
        series = {f"member {i}": np.asarray(m["records"]["left"]) / s.depth for i, m in enumerate(members)}
        plot.save(plot.plot_series(members[0]["records"]["time"], series, xlabel="t [s]",
                                   title="3-D slot hopper: mass discharged [kg per m of slot]"), folder / "discharge.png")
        final = members[0]["final"]
        p = final.particles
        act = np.asarray(p.active)
        speed = np.linalg.norm(np.asarray(p.vel), axis=1)
        plot.save(plot.plot_section_3d(np.asarray(p.pos)[act], np.asarray(p.radius)[act], final.walls, speed[act],
                                       "speed [m/s]", "3-D slot hopper, seen along the slot: the final state"),
                  folder / "snapshot.png")
        return [folder / "discharge.png", folder / "snapshot.png"]


# ---- shear tester --------------------------------------------------------------------------


class ShearTesterRun(_Base):
    name, settings, summary = "shear-tester", st.TesterRun, "effective friction of a sheared sample under loads (seed, section 12)"
    schema = st.TESTER_RUN_FILE

    def quick(self):
        return st.TesterRun(tester=st.quick_tester())

    def prepare(self, s: st.TesterRun, key, progress: bool):
        state, config = st.prepare(s.tester, key, progress)
        return state, st.tester_params(s.tester, mu=s.mu, mu_wall=s.mu_wall), config

    def plan(self, s: st.TesterRun, state, config) -> Plan:
        return Plan(s.tester.n_steps, st.shear_observe, s.tester.record_every)

    def outcomes(self, s: st.TesterRun, start, final, records, config) -> dict:
        nu = np.asarray(st.effective_friction(s.tester, records["shear"], records["normal"]))
        return {"loads": list(s.tester.loads), "nu": nu.tolist(), "n_particles": int(start.particles.n)}

    def figures(self, s: st.TesterRun, members: list, folder: Path) -> list:
        return [self._trace(s, members, folder), self._snapshot(members[0], folder)]

    def _trace(self, s: st.TesterRun, members: list, folder: Path) -> Path:
        rec = members[0]["records"]
        x = 1e3 * s.tester.shear_speed * rec["time"]
        stage = 1e3 * s.tester.shear_speed * s.tester.steps_per_stage * s.tester.dt
        edges = stage * np.arange(1, len(s.tester.loads))
        fig = plot.plot_shear_trace(x, rec["shear"], rec["normal"], edges, title=f"shear tester at mu = {s.mu:g}")
        plot.save(fig, folder / "shear_trace.png")
        return folder / "shear_trace.png"


class ShearCell3DRun(ShearTesterRun):
    """The 3-D cell of spheres (:mod:`dem_jax.scenarios.shear_cell_3d`), the same outcomes;
    ``dem-jax run shear-tester --dim 3``. Its trajectory is exported for a 3-D view."""

    summary = "effective friction of a sheared sample of spheres under loads (the 3-D cell)"
    schema = sc.CELL_RUN_FILE

    @staticmethod
    def settings():
        return st.TesterRun(tester=sc.ShearCell3D(), mu=0.4)

    def quick(self):
        return st.TesterRun(tester=sc.quick_cell(), mu=0.4)

    def figures(self, s: st.TesterRun, members: list, folder: Path) -> list:
        return [self._trace(s, members, folder)]


# ---- sampling cutter -----------------------------------------------------------------------

class CutterRun(_Base):
    name, settings, summary = "cutter", ct.Cutter, "bias of a cross-stream sampling cutter (seed, section 4)"
    schema = ct.CUTTER_FILE

    def quick(self):
        return ct.Cutter.small()

    def prepare(self, s: ct.Cutter, key, progress: bool):
        layer = ct.stream(s, key)
        walls, bodies = ct.cutter_walls(s)
        params = ct.cutter_params(s)
        state, config = start_state(layer, params, ct.config_for(s, layer, walls), walls, bodies, grow=True)
        return state, params, config

    def plan(self, s: ct.Cutter, state, config) -> Plan:
        return Plan(s.n_steps, _cutter_observe(s, config), s.record_every)

    def extend(self, s: ct.Cutter, records: dict, steps_done: int) -> int:
        """Run on by ``linger`` while particles are neither sampled nor gone, and moved in or out
        of the sample during the last ``linger``, for at most ``max_linger``."""
        extra = int(math.ceil(s.linger / s.dt / s.record_every)) * s.record_every
        if records["active"][-1] == records["sampled"][-1] or steps_done >= s.n_steps + s.max_linger / s.dt:
            return 0
        if steps_done > s.n_steps:
            last = slice(-(extra // s.record_every), None)
            if np.all(records["active"][last] == records["active"][last][0]) and \
                    np.all(records["sampled"][last] == records["sampled"][last][0]):
                return 0
        return extra

    def outcomes(self, s: ct.Cutter, start, final, records, config) -> dict:
        score = float(ct.score(s, final, start.particles))
        sampled = int(records["sampled"][-1])
        return {"score": score, "sampled": sampled, "unresolved": int(records["active"][-1]) - sampled,
                "n_particles": int(np.sum(np.asarray(start.particles.active)))}

    def figures(self, s: ct.Cutter, members: list, folder: Path) -> list:
        rec = members[0]["records"]
        fig = plot.plot_series(rec["time"], {k: rec[k] for k in ("sampled", "left", "active")}, xlabel="t [s]",
                               ylabel="particles", title=f"cutter {s.design}: where the particles are")
        plot.save(fig, folder / "counts.png")
        d = 2 * np.asarray(members[0]["final"].particles.radius)
        return [folder / "counts.png", self._snapshot(members[0], folder, color=d)]


# ---- vibration segregation ---------------------------------------------------------------


class ShakenBoxRun(_Base):
    name, settings, summary = ("shaken-box", vs.ShakenBox,
                               "segregation by size or density in a vertically shaken box (seed, section 7)")
    schema = vs.SHAKEN_BOX_FILE

    def quick(self):
        return vs.ShakenBox.size_case(width=0.33, rows_a=2, depth_b=0.04, duration=2.0)

    def prepare(self, s: vs.ShakenBox, key, progress: bool):
        bed = vs.prepare(s, key, progress)
        walls, bodies = vs.shaken_walls(s, dtype=bed.pos.dtype)
        params = vs.box_params(s, dtype=bed.pos.dtype)
        state, config = start_state(bed, params, vs.config_for(s, bed), walls, bodies, grow=True, max_overlap=0.1)
        return state, params, config

    def plan(self, s: vs.ShakenBox, state, config) -> Plan:
        return Plan(s.n_steps, _box_observe(s), s.record_every, max_overlap=0.1)

    def outcomes(self, s: vs.ShakenBox, start, final, records, config) -> dict:
        t, sep = records["time"], records["separation"]
        return {"separation_rate": vs.separation_rate(t, sep), "separation_start": float(sep[0]),
                "separation_end": float(sep[-1]), "index_start": float(records["index"][0]),
                "index_end": float(records["index"][-1]), "gamma": s.gamma, "n_discs": int(start.particles.n)}

    def figures(self, s: vs.ShakenBox, members: list, folder: Path) -> list:
        return self._series(members, folder, "segregation.png", {"separation": "separation", "index": "index"},
                            members[0]["records"]["time"], "t [s]", f"shaken box ({s.kind}): Gamma = {s.gamma:.2f}",
                            color=True)


# ---- conveyor belt -------------------------------------------------------------------------


class ConveyorRun(_Base):
    name, settings, summary = ("conveyor", cv.Conveyor,
                               "segregation of a binary ore on a belt over idlers (seed, section 8)")
    schema = cv.CONVEYOR_FILE

    def quick(self):
        return cv.Conveyor.small()

    def prepare(self, s: cv.Conveyor, key, progress: bool):
        bed = cv.prepare(s, key, progress)
        params = cv.conveyor_params(s, bed.pos.dtype)
        state, config = start_state(bed, params, cv.config_for(s, bed), cv.belt_walls(s, dtype=bed.pos.dtype),
                                    grow=True, max_overlap=0.1)
        return state, params, config

    def plan(self, s: cv.Conveyor, state, config) -> Plan:
        return Plan(s.n_steps, _conveyor_observe(s), s.record_every, max_overlap=0.1)

    def outcomes(self, s: cv.Conveyor, start, final, records, config) -> dict:
        t, sep = records["time"], records["separation"]
        return {"distance": float(t[-1] * s.belt_speed), "separation_start": float(sep[0]),
                "separation_end": float(sep[-1]), "separation_rate": float(np.polyfit(t * s.belt_speed, sep, 1)[0]),
                "index_start": float(records["index"][0]), "index_end": float(records["index"][-1]),
                "period": cv.passage_period(t, records["y"]), "speed": float(np.mean(records["vx"])),
                "n_particles": int(start.particles.n)}

    def figures(self, s: cv.Conveyor, members: list, folder: Path) -> list:
        return self._series(members, folder, "segregation.png", {"separation": "separation", "index": "index"},
                            members[0]["records"]["time"] * s.belt_speed, "distance travelled [m]",
                            f"conveyor belt at {s.belt_speed:g} m/s, D = {s.size_ratio:g}", color=True)


# ---- centrifugal mill ----------------------------------------------------------------------


class CentrifugalMillRun(_Base):
    name, settings, summary = ("centrifugal-mill", cm.CentrifugalMill,
                               "charge profiles and power of a centrifugal mill (seed, section 5)")
    schema = cm.CENTRIFUGAL_MILL_FILE

    def quick(self):
        return cm.CentrifugalMill(diameter=0.15, path_diameter=0.06, lifter_height=0.008, spin_up=1.5, measure=1.0)

    def prepare(self, s: cm.CentrifugalMill, key, progress: bool):
        charge = cm.prepare(s, key)
        params = cm.mill_params(s)
        state, config = start_state(charge, params, cm.config_for(s, charge), cm.shell(s), cm.mill_bodies(s),
                                    grow=True, max_overlap=0.2)
        return state, params, config

    def plan(self, s: cm.CentrifugalMill, state, config) -> Plan:
        return Plan(s.steps(s.spin_up) + s.steps(s.measure), cm.observe, s.record_every, max_overlap=0.2)

    def outcomes(self, s: cm.CentrifugalMill, start, final, records, config) -> dict:
        k = s.steps(s.spin_up) // s.record_every
        return {"steadiness": cm.steadiness(records["local"][k:]), "torque": float(records["torque"][k:].mean()),
                "power": float(records["power"][k:].mean()), "n_discs": int(start.particles.n)}

    def figures(self, s: cm.CentrifugalMill, members: list, folder: Path) -> list:
        plt = plot._plt()
        rec = members[0]["records"]
        k = s.steps(s.spin_up) // s.record_every
        occ = cm.profile(rec["local"][k:], s.radius)
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.imshow(occ.T, origin="lower", extent=[-s.radius, s.radius, -s.radius, s.radius], cmap="viridis")
        ax.set(xlabel="x along the arm [m]", ylabel="y [m]", title=f"charge profile in the arm frame, loading {s.loading:g}")
        plot.save(fig, folder / "profile.png")
        return [folder / "profile.png", self._snapshot(members[0], folder)]


# ---- dragline ------------------------------------------------------------------------------


class DraglineRun(_Base):
    name, settings, summary = ("dragline", dg.Dragline,
                               "a free dragline bucket on cables filling in overburden (seed, section 6)")
    schema = dg.DRAGLINE_FILE

    def quick(self):
        return dg.Dragline(bed_length=10.0, bed_depth=1.2, sizes=(0.15, 0.25), duration=4.0, lift_time=2.5,
                           settle_steps=30_000)

    def prepare(self, s: dg.Dragline, key, progress: bool):
        bed, _ = dg.prepare(s, key, progress)
        walls, bodies, _ = dg.rig(s, bed)
        params = dg.params(s)
        state, config = start_state(bed, params, dg.config_for(s, bed, walls), walls, bodies, grow=True, max_overlap=0.2)
        return state, params, config

    def plan(self, s: dg.Dragline, state, config) -> Plan:
        return Plan(s.n_steps, dg.observe, s.record_every, max_overlap=0.2)

    def _series(self, s: dg.Dragline, start, records) -> dict:
        p = start.particles
        _, _, outline_cm = dg.rig(s, p)
        mass = dg.mass_inside(records["local"], p.mass, p.active, outline_cm)
        down = np.asarray(s.gravity) / dg.G
        return {"t": records["time"], "drag": records["force"] @ np.asarray([-1.0, 0.0]) / s.weight,
                "load": records["force"] @ down / s.weight, "mass": mass / s.bucket_mass, "angle": records["angle"]}

    def outcomes(self, s: dg.Dragline, start, final, records, config) -> dict:
        out = dg.headline(s, self._series(s, start, records))
        out["n_particles"] = int(start.particles.n)
        return out

    def figures(self, s: dg.Dragline, members: list, folder: Path) -> list:
        series = self._series(s, members[0]["start"], members[0]["records"])
        fig = plot.plot_series(series["t"], {"drag / W": series["drag"], "load / W": series["load"],
                                             "spoil mass / bucket mass": series["mass"]},
                               xlabel="t [s]", title=f"dragline ({s.bucket}): drag, load and fill")
        plot.save(fig, folder / "fill.png")
        return [folder / "fill.png", self._snapshot(members[0], folder)]


SCENARIOS = {spec.name: spec for spec in (BallMillRun(), TumblerRun(), HopperRun(), ShearTesterRun(), CutterRun(),
                                          ShakenBoxRun(), ConveyorRun(), CentrifugalMillRun(), DraglineRun())}
"""Every scenario ``dem-jax run`` runs, by its command-line name."""

SCENARIOS_3D = {spec.name: spec for spec in (ShearCell3DRun(), BallMill3DRun(), Hopper3DRun())}
"""The scenarios ``dem-jax run NAME --dim 3`` runs."""
