"""Every bad input is refused at the door with an error that names the field."""

import numpy as np
import pytest

import dem_jax as dj


def ok_inputs():
    parts = dj.make_discs([[0.002, 0.002], [0.005, 0.002]], 1e-3)
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (0.0, 0.0), (0.01, 0.01))
    return parts, params, cfg


def run(parts=None, params=None, cfg=None, **kw):
    p0, q0, c0 = ok_inputs()
    return dj.run(parts or p0, params or q0, cfg or c0, 20, walls=dj.box_walls((0, 0), (0.01, 0.01)), **kw)


def test_good_inputs_run():
    res = run()
    assert int(res.state.step) == 20


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(eps=0.0), "eps"),
        (dict(eps=1.2), "eps"),
        (dict(eps_wall=-0.1), "eps_wall"),
        (dict(mu=-0.1), "mu"),
        (dict(mu_wall=-1.0), "mu_wall"),
        (dict(kn=0.0), "kn"),
        (dict(kn=float("nan")), "kn"),
        (dict(gravity=(0.0, float("inf"))), "gravity"),
    ],
)
def test_bad_params(kwargs, field):
    base = dict(kn=1e4, mu=0.5, eps=0.5)
    with pytest.raises(ValueError, match=rf"ContactParams\.{field}\b"):
        run(params=dj.make_params(**{**base, **kwargs}))


def test_bad_radius_density_and_nan():
    with pytest.raises(ValueError, match=r"Particles\.radius"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.005, 0.002]], [1e-3, -1e-3]))
    with pytest.raises(ValueError, match=r"Particles\.mass"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.005, 0.002]], 1e-3, density=[2500.0, 0.0]))
    with pytest.raises(ValueError, match=r"Particles\.pos must be finite"):
        run(parts=dj.make_discs([[0.002, np.nan], [0.005, 0.002]], 1e-3))
    with pytest.raises(ValueError, match=r"Particles\.vel must be finite"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.005, 0.002]], 1e-3, vel=[[0, np.inf], [0, 0]]))


def test_outside_domain_and_overlap():
    with pytest.raises(ValueError, match=r"Particles\.pos: particle 1 .* outside the domain"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.02, 0.002]], 1e-3))
    with pytest.raises(ValueError, match=r"initial overlap"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.0035, 0.002]], 1e-3))


def test_timestep_above_the_rule():
    parts, params, cfg = ok_inputs()
    with pytest.raises(ValueError, match=r"SimConfig\.dt=.* exceeds the stable limit"):
        run(cfg=cfg.replace(dt=cfg.dt * 2))
    res = run(cfg=cfg.replace(dt=cfg.dt * 1.5), allow_large_dt=True)  # explicit opt-out
    assert int(res.state.step) == 20


def test_bad_config_and_walls():
    parts, params, cfg = ok_inputs()
    with pytest.raises(ValueError, match=r"SimConfig\.rebuild must be"):
        run(cfg=cfg.replace(rebuild="sometimes"))
    with pytest.raises(ValueError, match=r"SimConfig\.max_neighbors"):
        run(cfg=cfg.replace(max_neighbors=0))
    with pytest.raises(ValueError, match=r"SimConfig\.cell_size"):
        run(cfg=cfg.replace(cell_size=1e-3))
    with pytest.raises(ValueError, match=r"Walls: segment 0 has zero length"):
        dj.run(parts, params, cfg, 20, walls=dj.make_walls([[0, 0]], [[0, 0]]))
    with pytest.raises(ValueError, match=r"Particles\.material"):
        run(parts=dj.make_discs([[0.002, 0.002], [0.005, 0.002]], 1e-3, material=[0, 3]))
    with pytest.raises(ValueError, match=r"n_steps=25 must be a multiple"):
        dj.run(parts, params, cfg.replace(rebuild="fixed", rebuild_every=10), 25)
    with pytest.raises(ValueError, match=r"periodic_z needs a 3-D domain"):
        run(cfg=cfg.replace(periodic_z=True))
    with pytest.raises(ValueError, match=r"outflow_y opens the bottom of a domain that periodic_y closes"):
        run(cfg=cfg.replace(periodic_y=True, outflow_y=0.001))
    with pytest.raises(ValueError, match=r"periodic_y needs at least 3 cells across: domain length along y"):
        run(cfg=cfg.replace(periodic_y=True, cell_size=0.004))


def test_too_fast_at_the_door():
    parts, params, cfg = ok_inputs()
    fast = parts.replace(vel=parts.vel.at[0, 0].set(50.0))
    with pytest.raises(ValueError, match=r"SimConfig\.rebuild_every=.* moves"):
        run(parts=fast)


def test_a_wall_through_a_disc_is_refused_like_an_overlapping_pair():
    """A disc cut by a wall at t = 0 would start with a force hundreds of times its weight;
    it is refused with the same tolerance as particle-particle overlap, naming particle and
    segment."""
    p0, params, cfg = ok_inputs()
    floor = dj.make_walls([[0.0, 0.0011]], [[0.01, 0.0011]])  # 0.9 mm below the first disc's centre
    parts = dj.make_discs([[0.002, 0.002], [0.005, 0.004]], 1e-3)
    with pytest.raises(ValueError, match=r"particle 0 .* overlaps wall segment 0 .* by 0.1 of its radius.*max_overlap=0.05"):
        dj.run(parts, params, cfg, 20, walls=floor)
    dj.run(parts, params, cfg, 20, walls=floor, max_overlap=0.2)  # the same tolerance as for pairs
    # a wall of a moving body counts alike
    lid = dj.make_walls([[0.0045, 0.002]], [[0.0045, 0.006]], body=0)  # vertical, 0.5 mm from disc 1's centre
    with pytest.raises(ValueError, match=r"particle 1 .* overlaps wall segment 0"):
        dj.run(parts, params, cfg, 20, walls=lid, bodies=dj.make_bodies([[0.0045, 0.002]], vel=[[0.01, 0.0]]))
