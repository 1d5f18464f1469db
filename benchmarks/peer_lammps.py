"""Side-by-side throughput against LAMMPS (the peer), same packing, same contact law.

LAMMPS (Debian package ``lammps``: ``apt-get install lammps``) runs 2-D
``pair_style gran/hooke/history`` with ``fix enforce2d``, ``fix wall/gran`` box walls and
gravity; dem-jax runs the same settled packing (same N, radii, positions, density, kn, kt, mu,
rebuild interval, skin) in float32. Two comparisons, each side by side:

- per core: both pinned to core 0 (``taskset -c 0``; LAMMPS one rank, dem-jax one process);
- per machine: LAMMPS with one MPI rank per core (``mpirun -np C``), dem-jax one process on
  all C cores (a single system; XLA:CPU's threads).

Each dem-jax figure is ``benchmarks/throughput.py`` in a subprocess. Prints particle-steps
per second and the ratio ours / LAMMPS.

    python benchmarks/peer_lammps.py --n 4000 16000 --rebuild-every 10 100 [--json]
    python benchmarks/peer_lammps.py --dim 3 --n 4000 32000 --rebuild-every 10 100

With ``--dim 3`` both run the settled bed of spheres of ``settled_packing_3d`` in a box of
planes (LAMMPS: 3-D ``gran/hooke/history``, ``fix wall/gran`` planes), kn = 1e4 N/m.

Differences that do not change the work per step: LAMMPS damps with gamma_n * m_eff (one
gamma_n, set here for the mean pair mass) where dem-jax uses 2 gamma sqrt(m_eff k_n) per pair.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from packing import KN, KN_3D, settled_packing, settled_packing_3d  # noqa: E402

import dem_jax as dj  # noqa: E402


def write_lammps(tmp: pathlib.Path, n: int, rebuild_every: int, steps: int):
    packing, width, height = settled_packing(n)
    pos, r = packing["pos"], packing["radius"]
    top = height + 1e-3
    parts = dj.make_discs(pos, r)
    params = dj.make_params(kn=KN, mu=0.5, eps=0.5)
    dt = dj.stable_timestep(parts, params)
    m_mean = float(np.mean(np.asarray(parts.mass)))
    gamma = float(dj.damping_ratio(0.5))
    gamma_n = 2 * gamma * np.sqrt(KN / (m_mean / 2))  # LAMMPS: F_damp = m_eff gamma_n v_n
    data = ["LAMMPS data file: dem-jax settled packing", "", f"{n} atoms", "1 atom types", "",
            f"-0.001 {width + 0.001} xlo xhi", f"-0.001 {top + 0.002} ylo yhi", "-0.0005 0.0005 zlo zhi", "",
            "Atoms # sphere", ""]
    for i, ((x, y), ri) in enumerate(zip(pos, r), start=1):
        data.append(f"{i} 1 {2 * ri:.9e} 2500.0 {x:.9e} {y:.9e} 0.0")
    (tmp / "packing.data").write_text("\n".join(data) + "\n")
    kt = 2.0 / 7.0 * KN
    script = f"""
units si
dimension 2
atom_style sphere
boundary f f p
newton off
comm_modify vel yes
read_data packing.data
set type 1 density/disc 2500.0
pair_style gran/hooke/history {KN} {kt} {gamma_n} {0.5 * gamma_n} 0.5 1
pair_coeff * *
neighbor 0.0002 bin
neigh_modify every {rebuild_every} delay 0 check no
fix grav all gravity 9.81 vector 0 -1 0
fix integ all nve/sphere disc
fix 2d all enforce2d
fix wx all wall/gran hooke/history {KN} {kt} {gamma_n} {0.5 * gamma_n} 0.5 1 xplane 0.0 {width}
fix wy all wall/gran hooke/history {KN} {kt} {gamma_n} {0.5 * gamma_n} 0.5 1 yplane 0.0 {top}
timestep {dt}
thermo 0
run 200
run {steps}
"""
    (tmp / "in.bench").write_text(script)


def write_lammps_3d(tmp: pathlib.Path, n: int, rebuild_every: int, steps: int):
    packing, side, height = settled_packing_3d(n)
    pos, r = packing["pos"], packing["radius"]
    top = height + 1e-3
    parts = dj.make_spheres(pos, r)
    params = dj.make_params(kn=KN_3D, mu=0.5, eps=0.5, gravity=(0, 0, -9.81))
    dt = dj.stable_timestep(parts, params)
    m_mean = float(np.mean(np.asarray(parts.mass)))
    gamma_n = 2 * float(dj.damping_ratio(0.5)) * np.sqrt(KN_3D / (m_mean / 2))  # LAMMPS: F_damp = m_eff gamma_n v_n
    data = ["LAMMPS data file: dem-jax settled packing of spheres", "", f"{n} atoms", "1 atom types", "",
            f"-0.001 {side + 0.001} xlo xhi", f"-0.001 {side + 0.001} ylo yhi", f"-0.001 {top + 0.001} zlo zhi", "",
            "Atoms # sphere", ""]
    data += [f"{i} 1 {2 * ri:.9e} 2500.0 {x:.9e} {y:.9e} {z:.9e}" for i, ((x, y, z), ri) in enumerate(zip(pos, r), start=1)]
    (tmp / "packing.data").write_text("\n".join(data) + "\n")
    law = f"{KN_3D} {2.0 / 7.0 * KN_3D} {gamma_n} {0.5 * gamma_n} 0.5 1"
    script = f"""
units si
atom_style sphere
boundary f f f
newton off
comm_modify vel yes
read_data packing.data
pair_style gran/hooke/history {law}
pair_coeff * *
neighbor 0.0002 bin
neigh_modify every {rebuild_every} delay 0 check no
fix grav all gravity 9.81 vector 0 0 -1
fix integ all nve/sphere
fix wx all wall/gran hooke/history {law} xplane 0.0 {side}
fix wy all wall/gran hooke/history {law} yplane 0.0 {side}
fix wz all wall/gran hooke/history {law} zplane 0.0 NULL
timestep {dt}
thermo 0
run 200
run {steps}
"""
    (tmp / "in.bench").write_text(script)


CORES = len(os.sched_getaffinity(0))


def run_lammps(n, rebuild_every, steps, lmp="lmp", ranks=1, dim=2):
    """LAMMPS on one pinned core (ranks=1) or with ``ranks`` MPI ranks, one per core."""
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        (write_lammps_3d if dim == 3 else write_lammps)(tmp, n, rebuild_every, steps)
        cmd = [lmp, "-in", "in.bench", "-log", "none"]
        if ranks == 1:
            cmd = ["taskset", "-c", "0", *cmd]
        else:
            cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks), "--bind-to", "core", *cmd]
        out = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=3600,
                             env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp)})
        if out.returncode:
            raise RuntimeError(f"LAMMPS failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
        loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out.stdout)
        seconds, procs, nsteps, atoms = loops[-1]
        return {"seconds": float(seconds), "procs": int(procs), "steps": int(nsteps), "atoms": int(atoms),
                "particle_steps_per_s": int(atoms) * int(nsteps) / float(seconds)}


def run_ours(n, rebuild_every, steps, pinned: bool, dim=2) -> float:
    """dem-jax particle-steps per second (float32) in a subprocess, pinned to core 0 or not."""
    cmd = [sys.executable, str(pathlib.Path(__file__).parent / "throughput.py"), "--n", str(n), "--rebuild-every",
           str(rebuild_every), "--dtype", "float32", "--particle-steps", str(n * steps * (4 if dim == 3 else 1)),
           "--dim", str(dim), "--json"]
    out = subprocess.run((["taskset", "-c", "0"] if pinned else []) + cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["rows"][0]["particle_steps_per_s"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[4000, 16000])
    ap.add_argument("--rebuild-every", type=int, nargs="+", default=[10, 100])
    ap.add_argument("--particle-steps", type=float, default=4e7)
    ap.add_argument("--lmp", default=shutil.which("lmp") or "lmp")
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not shutil.which(args.lmp):
        sys.exit("LAMMPS not found: install Debian's package with `apt-get install lammps` (binary `lmp`)")
    rows = []
    print(f"{'N':>7} {'n_s':>4} {'LAMMPS 1 core':>13} {'ours 1 core':>11} {'per core':>8} "
          f"{f'LAMMPS {CORES} ranks':>15} {f'ours {CORES} cores':>13} {'per machine':>11}   (M particle-steps/s)")
    for n in args.n:
        steps = int(max(500, args.particle_steps // n))
        for ns in args.rebuild_every:
            steps_ns = steps // ns * ns
            row = {"n": n, "rebuild_every": ns, "steps": steps_ns, "cores": CORES}
            for mode, ranks, pinned in (("per_core", 1, True), ("per_machine", CORES, False)):
                peer = run_lammps(n, ns, steps_ns, args.lmp, ranks, args.dim)["particle_steps_per_s"]
                ours = run_ours(n, ns, steps_ns, pinned, args.dim)
                row[mode] = {"lammps": peer, "dem_jax": ours, "ratio": ours / peer}
            rows.append(row)
            a, b = row["per_core"], row["per_machine"]
            print(f"{n:>7} {ns:>4} {a['lammps'] / 1e6:>13.2f} {a['dem_jax'] / 1e6:>11.2f} {a['ratio']:>8.2f} "
                  f"{b['lammps'] / 1e6:>15.2f} {b['dem_jax'] / 1e6:>13.2f} {b['ratio']:>11.2f}", flush=True)
    if args.json:
        print(json.dumps({"benchmark": "peer_lammps", "dim": args.dim, "rows": rows}))


if __name__ == "__main__":
    main()
