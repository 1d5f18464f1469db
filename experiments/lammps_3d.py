"""The 3-D engine side by side with LAMMPS (the peer) on identical cases, float64.

LAMMPS: Debian's ``lmp`` (``apt-get install lammps``), ``pair_style gran/hooke/history`` and
``gran/hertz/history``, ``fix wall/gran`` planes, ``fix nve/sphere``. dem-jax runs the same
spheres, parameters and step, once with LAMMPS' integration (the dashpots see the half-step
velocities, ``SimConfig.force_velocities="half-step"``) and once with its own default (the
predicted full-step velocities).

Cases:
  restitution  head-on linear collisions at 20 and 50 steps per collision;
  oblique      sphere-sphere and sphere-plane impacts with spin and friction (linear; Hertz
               elastic, where LAMMPS' gran/hertz/history has the same law: its damping grows
               with the overlap differently from the LIGGGHTS-type damping of ours);
  bed          spheres poured into a box settle; final potential energy and coordination over
               an ensemble of pours.

    python experiments/lammps_3d.py [--cases restitution oblique bed] [--members 4] [--json]

Parameter mapping: LAMMPS damps with m_eff gamma_n v_n; ours with 2 gamma(eps) sqrt(m_eff k_n)
v_n, so gamma_n = 2 gamma sqrt(k_n / m_eff) for one size of spheres (every case here).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import subprocess
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import dem_jax as dj  # noqa: E402
from dem_jax.contact.hertz import effective_moduli  # noqa: E402
from dem_jax.space import near_pairs  # noqa: E402

RHO = 2500.0
G = 9.81


def lammps_path() -> str | None:
    return shutil.which("lmp")


def run_lammps(pos, vel, omega, radius, dt, n_steps, pair: str, walls: list[str], box, gravity: bool,
               lmp: str = "lmp") -> dict:
    """Run LAMMPS on these spheres; the final positions, velocities and spins as arrays."""
    pos, vel, omega = (np.asarray(a, np.float64).reshape(-1, 3) for a in (pos, vel, omega))
    radius = np.broadcast_to(np.asarray(radius, np.float64), (len(pos),))
    (x0, y0, z0), (x1, y1, z1) = box
    data = ["dem-jax spheres", "", f"{len(pos)} atoms", "1 atom types", "", f"{x0} {x1} xlo xhi", f"{y0} {y1} ylo yhi",
            f"{z0} {z1} zlo zhi", "", "Atoms # sphere", ""]
    data += [f"{i} 1 {2 * r:.17g} {RHO} {x:.17g} {y:.17g} {z:.17g}" for i, (r, (x, y, z)) in enumerate(zip(radius, pos), 1)]
    data += ["", "Velocities", ""]
    data += [f"{i} {v[0]:.17g} {v[1]:.17g} {v[2]:.17g} {w[0]:.17g} {w[1]:.17g} {w[2]:.17g}"
             for i, (v, w) in enumerate(zip(vel, omega), 1)]
    script = "\n".join([
        "units si", "atom_style sphere", "atom_modify map array", "boundary f f f", "newton off", "comm_modify vel yes",
        "read_data spheres.data", f"pair_style {pair}", "pair_coeff * *", f"neighbor {0.4 * radius.min():.17g} bin",
        "neigh_modify delay 0 every 1 check yes", *(f"fix w{k} all wall/gran {w}" for k, w in enumerate(walls)),
        *(["fix grav all gravity 9.81 vector 0 0 -1"] if gravity else []), "fix integ all nve/sphere",
        f"timestep {dt:.17g}", "thermo 0", f"run {n_steps}",
        "write_dump all custom final.dump id x y z vx vy vz omegax omegay omegaz modify sort id format float %.17g",
    ])
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        (tmp / "spheres.data").write_text("\n".join(data) + "\n")
        (tmp / "in.case").write_text(script + "\n")
        out = subprocess.run([lmp, "-in", "in.case", "-log", "none", "-screen", "none"], cwd=tmp, capture_output=True,
                             text=True, timeout=3600, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "HOME": d})
        if out.returncode or not (tmp / "final.dump").exists():
            raise RuntimeError(f"LAMMPS failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
        rows = np.loadtxt(tmp / "final.dump", skiprows=9, ndmin=2)
    return {"pos": rows[:, 1:4], "vel": rows[:, 4:7], "omega": rows[:, 7:10]}


def run_ours(pos, vel, omega, radius, dt, n_steps, params, model: str, planes, box, force_velocities: str) -> dict:
    sp = dj.make_spheres(pos, radius, density=RHO, vel=vel, omega=omega)
    cfg = dj.make_config(sp, dt, *box, skin=0.4 * float(np.min(radius)), walls=planes, contact_model=model,
                         force_velocities=force_velocities, max_neighbors=16)
    p = dj.run(sp, params, cfg, n_steps, walls=planes, allow_large_dt=True, grow=True).state.particles
    return {"pos": np.asarray(p.pos), "vel": np.asarray(p.vel), "omega": np.asarray(p.omega)}


def sphere_mass(r):
    return RHO * 4.0 / 3.0 * np.pi * r**3


def linear_case(eps, mu, kn, m_eff):
    """(our params, the LAMMPS pair and wall/gran arguments) of one linear law."""
    params = dj.make_params("linear", kn=kn, eps=eps, mu=mu, ct_ratio=0.5, gravity=(0, 0, -G))
    gamma = float(dj.damping_ratio(eps))
    gamma_n = 2 * gamma * np.sqrt(kn / m_eff)
    args = f"{kn:.17g} {2 / 7 * kn:.17g} {gamma_n:.17g} {0.5 * gamma_n:.17g} {mu} 1"
    return params, args


def restitution(steps_per_collision, eps, lmp, r=0.005, v=1.0):
    """Head-on restitution: (set, LAMMPS, ours with LAMMPS' integration, ours default)."""
    m_eff = sphere_mass(r) / 2
    kn = 1e4
    params, args = linear_case(eps, 0.3, kn, m_eff)
    params = params.replace(gravity=jnp.zeros(3))
    dt = dj.collision_time(kn, m_eff, eps) / steps_per_collision
    pos = [[0.05, 0.05, 0.05], [0.05 + 2 * r + 2.5 * v * dt, 0.05, 0.05]]
    vel = [[v / 2, 0, 0], [-v / 2, 0, 0]]
    box = ((0.0, 0.0, 0.0), (0.2, 0.1, 0.1))
    n = 6 * steps_per_collision
    out = {"steps_per_collision": steps_per_collision, "eps": eps}
    peer = run_lammps(pos, vel, np.zeros((2, 3)), r, dt, n, f"gran/hooke/history {args}", [], box, False, lmp)
    out["lammps"] = (peer["vel"][1, 0] - peer["vel"][0, 0]) / v
    for fv in ("half-step", "predicted"):
        ours = run_ours(pos, vel, np.zeros((2, 3)), r, dt, n, params, "linear", dj.no_planes(), box, fv)
        out[fv] = (ours["vel"][1, 0] - ours["vel"][0, 0]) / v
    return out


def oblique_cases(lmp, r=0.005):
    """Oblique impacts with spin and friction: the largest relative difference in the outgoing
    velocities and spins between LAMMPS and ours (LAMMPS' integration), per case."""
    box = ((0.0, 0.0, 0.0), (0.2, 0.1, 0.1))
    m = sphere_mass(r)
    kn = 1e4
    floor = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    rows = []
    spin = np.array([[30.0, -80.0, 15.0], [-20.0, 40.0, 60.0]])
    for name, mu, eps in (("sticking", 0.8, 0.7), ("sliding", 0.1, 0.7)):
        # sphere-sphere: off-centre, with spins
        params, args = linear_case(eps, mu, kn, m / 2)
        params = params.replace(gravity=jnp.zeros(3))
        dt = dj.collision_time(kn, m / 2, eps) / 40
        pos = [[0.05, 0.05, 0.05], [0.05 + 1.6 * r, 0.05 + 1.2 * r, 0.05 + 0.2 * r]]
        vel = [[0.6, 0.1, 0.05], [-0.6, -0.2, 0.0]]
        rows.append(_compare(f"linear sphere-sphere, {name}", pos, vel, spin, r, dt, 400, params, "linear",
                             f"gran/hooke/history {args}", [], dj.no_planes(), box, False, lmp))
        # sphere-plane under gravity
        params, args = linear_case(eps, mu, kn, m)
        dt = dj.collision_time(kn, m, eps) / 40
        rows.append(_compare(f"linear sphere-floor, {name}", [[0.05, 0.05, r + 2e-4]], [[0.8, -0.3, -0.7]], spin[:1], r,
                             dt, 400, params, "linear", "gran/hooke/history 0 0 0 0 0 0",
                             [f"hooke/history {args} zplane 0.0 NULL"], floor, box, True, lmp))
    # Hertz-Mindlin, elastic (no damping), with friction: the same law in both
    youngs, poisson = 5e6, 0.3
    y_eff, g_eff = effective_moduli(youngs, poisson, youngs, poisson)
    for name, mu in (("sticking", 0.8), ("sliding", 0.1)):
        params = dj.make_params("hertz", youngs=youngs, poisson=poisson, eps=1.0, mu=mu, gravity=(0, 0, 0))
        args = f"{4 / 3 * y_eff:.17g} {8 * g_eff:.17g} 0 0 {mu} 0"
        dt = dj.stable_timestep(dj.make_spheres([[0, 0, 0], [1, 1, 1]], r), params, 40, impact_speed=1.5)
        pos = [[0.05, 0.05, 0.05], [0.05 + 1.6 * r, 0.05 + 1.2 * r, 0.05 + 0.2 * r]]
        vel = [[0.6, 0.1, 0.05], [-0.6, -0.2, 0.0]]
        rows.append(_compare(f"hertz sphere-sphere, {name}", pos, vel, spin, r, dt, 400, params, "hertz",
                             f"gran/hertz/history {args}", [], dj.no_planes(), box, False, lmp))
    return rows


def _compare(name, pos, vel, omega, r, dt, n, params, model, pair, walls, planes, box, gravity, lmp):
    peer = run_lammps(pos, vel, omega, r, dt, n, pair, walls, box, gravity, lmp)
    ours = run_ours(pos, vel, omega, r, dt, n, params, model, planes, box, "half-step")
    vin = np.abs(np.asarray(vel)).max()
    dv = np.abs(ours["vel"] - peer["vel"]).max() / vin
    dw = np.abs(ours["omega"] - peer["omega"]).max() / np.abs(peer["omega"]).max()
    turned = np.abs(peer["vel"] - np.asarray(vel)).max() / vin  # how much the impact changed the motion
    return {"case": name, "vel_rel_diff": float(dv), "omega_rel_diff": float(dw), "velocity_change": float(turned)}


def poured_bed(seed, r=0.002, n_side=(8, 8, 6)):
    """Spheres on a jittered lattice above the floor of a box, random velocities."""
    rng = np.random.default_rng(seed)
    side = 2 * r * 1.3
    idx = np.array(np.meshgrid(*[np.arange(k) for k in n_side], indexing="ij")).reshape(3, -1).T
    pos = (idx + 0.5) * side + np.array([0.0, 0.0, 2 * r]) + rng.uniform(-0.1, 0.1, idx.shape) * r
    box_hi = (n_side[0] * side, n_side[1] * side, n_side[2] * side + 6 * r)
    return pos, rng.normal(0, 0.05, pos.shape), box_hi


def bed_outcomes(pos, radius):
    """(potential energy [J] about z = 0, mean contacts per sphere) of a packing (host)."""
    m = sphere_mass(radius)
    i, j = near_pairs(pos, np.full(len(pos), radius))
    d = np.linalg.norm(pos[i] - pos[j], axis=1)
    return float(np.sum(m * G * pos[:, 2])), float(2 * np.sum(d < 2 * radius) / len(pos))


def bed(members, lmp, r=0.002, eps=0.5, mu=0.5, settle_s=0.25):
    """Final potential energy and coordination of a settled bed: LAMMPS and ours (both
    integrations), mean and standard deviation over ``members`` pours."""
    m = sphere_mass(r)
    kn = 2e3
    params, args = linear_case(eps, mu, kn, m / 2)
    dt = dj.collision_time(kn, m / 2, eps) / 25
    n = int(settle_s / dt)
    out = {name: [] for name in ("lammps", "half-step", "predicted")}
    for seed in range(members):
        pos, vel, hi = poured_bed(seed, r)
        box = ((0.0, 0.0, -0.001), (hi[0], hi[1], hi[2]))
        walls = [f"hooke/history {args} xplane 0.0 {hi[0]:.17g}", f"hooke/history {args} yplane 0.0 {hi[1]:.17g}",
                 f"hooke/history {args} zplane 0.0 NULL"]
        planes = dj.box_planes((0, 0, 0), hi, open_top=True)
        peer = run_lammps(pos, vel, np.zeros_like(vel), r, dt, n, f"gran/hooke/history {args}", walls, box, True, lmp)
        out["lammps"].append(bed_outcomes(peer["pos"], r))
        for fv in ("half-step", "predicted"):
            ours = run_ours(pos, vel, np.zeros_like(vel), np.full(len(pos), r), dt, n, params, "linear", planes, box, fv)
            out[fv].append(bed_outcomes(ours["pos"], r))
    return {"n": len(pos), "steps": n, "members": members,
            **{k: {"pe_mean": float(np.mean(np.array(v)[:, 0])), "pe_std": float(np.std(np.array(v)[:, 0], ddof=1)),
                   "z_mean": float(np.mean(np.array(v)[:, 1])), "z_std": float(np.std(np.array(v)[:, 1], ddof=1))}
               for k, v in out.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["restitution", "oblique", "bed"])
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    lmp = lammps_path()
    if lmp is None:
        sys.exit("LAMMPS not found: install Debian's package with `apt-get install lammps` (binary `lmp`)")
    result = {}
    if "restitution" in args.cases:
        rows = [restitution(n_c, e, lmp) for n_c in (20, 50) for e in (0.3, 0.5, 0.9)]
        result["restitution"] = rows
        print(f"{'steps/coll':>10} {'eps set':>8} {'LAMMPS':>10} {'ours, half-step':>16} {'ours, predicted':>16}")
        for row in rows:
            print(f"{row['steps_per_collision']:>10} {row['eps']:>8} {row['lammps']:>10.5f} {row['half-step']:>16.5f} "
                  f"{row['predicted']:>16.5f}")
    if "oblique" in args.cases:
        rows = oblique_cases(lmp)
        result["oblique"] = rows
        print(f"\n{'case':<34} {'max |dv| / v_in':>15} {'max |dw| / w':>13} {'impact changed v by':>20}")
        for row in rows:
            print(f"{row['case']:<34} {row['vel_rel_diff']:>15.2e} {row['omega_rel_diff']:>13.2e} "
                  f"{row['velocity_change']:>20.3f}")
    if "bed" in args.cases:
        b = bed(args.members, lmp)
        result["bed"] = b
        print(f"\nsettled bed, N = {b['n']}, {b['steps']} steps, {b['members']} pours (mean +- std over pours)")
        for k in ("lammps", "half-step", "predicted"):
            v = b[k]
            print(f"{k:>10}: potential energy {v['pe_mean']:.6g} +- {v['pe_std']:.2g} J, "
                  f"coordination {v['z_mean']:.3f} +- {v['z_std']:.3f}")
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
