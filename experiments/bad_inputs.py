"""Bad inputs through the command line: each case as a fresh ``dem-jax`` process, its exit
status, time and last line of stderr, as the table in docs/bad-inputs.md shows them.

    python experiments/bad_inputs.py
"""

import os
import subprocess
import tempfile
import time

from calibration.reference import SEED_REFERENCE

SEED = str(SEED_REFERENCE)
os.chdir(tempfile.mkdtemp(prefix="dem-jax-bad-inputs-"))


def w(name, data, mode="w"):
    with open(name, mode) as f:
        f.write(data)


w("kN.csv", "normal_force [kN],nu [-],nu_sigma [-]\n400,0.5,0.05\n300,0.5,0.05\n")
w("tiny.csv", "normal_force [N],nu [-],nu_sigma [-]\n0.4,0.5,0.05\n0.3,0.5,0.05\n")
w("million.csv", "normal_force [N],nu [-],nu_sigma [-]\n" + "".join(f"{1e6 - k},0.5,0.05\n" for k in range(1000)))
w("latin1.csv", "# operator: Jos\xe9\nnormal_force [N],nu [-],nu_sigma [-]\n400,0.5,0.1\n".encode("latin-1"), "wb")
w("junk.h5", os.urandom(2000), "wb")
w("a_file", "x")
w("bad_unit.toml", '[chamber]\nwidth = 0.04\n')
w("typo.toml", '[chamber]\nwidht = "40 mm"\n')
w("range.toml", '[particles]\naspect = 0.05\n')
w("noref.csv", "normal_force [N],nu [-]\n400,0.5\n")
w("fast_mill.toml", '[run]\nspeed = 4.0\n')
w("mill_typo.toml", '[mill]\nlifter = 8\n')
w("thin_slice.toml", '[mill]\nlength = "3 cm"\n')
w("weak.csv", "gamma [-],h_over_d [-],h_over_d_sigma [-],v2 [m^2/s^2],v2_sigma [m^2/s^2]\n0.8,5,0.1,0.1,0.01\n")
w("bed.toml", "[shaking]\ngammas = [10, 0.5]\n")
os.makedirs("held")
w("held/settings.toml", "# a run started with other settings\n")
w("held/run.json", "{}")
cases = [
 ("reference in kN where N was meant", ["calibrate","shear-tester","--quick","--reference","kN.csv","--out","o"]),
 ("loads of 0.4 N (below the sample weight scale)", ["calibrate","shear-tester","--quick","--reference","tiny.csv","--out","o"]),
 ("a reference of 1000 rows", ["calibrate","shear-tester","--quick","--reference","million.csv","--out","o"]),
 ("a Latin-1 reference file", ["calibrate","shear-tester","--quick","--reference","latin1.csv","--out","o"]),
 ("random bytes named .h5 as reference", ["calibrate","shear-tester","--quick","--reference","junk.h5","--out","o"]),
 ("a reference without nu_sigma", ["calibrate","shear-tester","--quick","--reference","noref.csv","--out","o"]),
 ("--out inside a file", ["calibrate","shear-tester","--quick","--out","a_file/sub"]),
 ("tester file: a length without unit", ["calibrate","shear-tester","--quick","--config","bad_unit.toml","--out","o"]),
 ("tester file: a misspelt key", ["calibrate","shear-tester","--quick","--config","typo.toml","--out","o"]),
 ("tester file: aspect ratio 0.05", ["calibrate","shear-tester","--quick","--config","range.toml","--out","o"]),
 ("--shape 0.5", ["calibrate","shear-tester","--quick","--shape","0.5","--out","o"]),
 ("--dim 3 with the seed's 400 N reference", ["calibrate","shear-tester","--dim","3","--quick","--reference",SEED,"--out","o"]),
 ("--dim 3 --shape 0.5,4", ["calibrate","shear-tester","--dim","3","--shape","0.5,4","--out","o"]),
 ("run --dim 3 of a 2-D scenario", ["run","tumbler","--dim","3","--out","o"]),
 ("vibrated bed: the shear tester's table", ["calibrate","vibrated-bed","--quick","--reference",SEED,"--out","o"]),
 ("vibrated bed: a strength of 0.8 g", ["calibrate","vibrated-bed","--quick","--reference","weak.csv","--out","o"]),
 ("vibrated bed: a parameter it does not have", ["calibrate","vibrated-bed","--quick","--fit","kn","--out","o"]),
 ("vibrated bed: --shape", ["calibrate","vibrated-bed","--quick","--shape","0.5,4","--out","o"]),
 ("vibrated bed file: a strength of 0.5 g", ["calibrate","vibrated-bed","--quick","--config","bed.toml","--out","o"]),
 ("export of a non-HDF5 file", ["export","junk.h5","--format","vtk"]),
 ("export to a .vtu name", ["export","junk.h5","--format","vtk","--out","x.vtu"]),
 ("plot of a non-HDF5 file", ["plot","junk.h5"]),
 ("run: a mill faster than 3 x critical", ["run","ball-mill","--config","fast_mill.toml","--out","o"]),
 ("run: a misspelt key", ["run","ball-mill","--config","mill_typo.toml","--out","o"]),
 ("run: a 3-D mill slice too thin to be periodic", ["run","ball-mill","--dim","3","--config","thin_slice.toml","--out","o"]),
 ("run: a folder that holds a run", ["run","tumbler","--quick","--out","held"]),
 ("run: --resume with other settings", ["run","tumbler","--quick","--out","held","--resume"]),
 ("run: --resume where no run is", ["run","tumbler","--quick","--out","nothing","--resume"]),
 ("run: --out inside a file", ["run","tumbler","--quick","--out","a_file/sub"]),
]
for what, args in cases:
    t = time.perf_counter()
    r = subprocess.run(["dem-jax", *args], capture_output=True, text=True)
    msg = (r.stderr.strip().splitlines() or [""])[-1]
    print(f"| {what} | `dem-jax {' '.join(args)}` | rc {r.returncode}, {time.perf_counter()-t:.1f} s: {msg[:220]} |")
