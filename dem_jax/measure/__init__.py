"""Measures of states and runs, pure and jittable (units SI; 2-D: per unit depth).

- :mod:`.balances`: energies, the contacts' dissipation, momenta, coordination, wall loads,
  centroids (2-D and 3-D states);
- :mod:`.fields`: the seed's toolkit (section 3): mixing and segregation index, surface bins,
  flow through a sample line, fixed and moving square bins, granular temperature, collision
  intensity;
- :mod:`.wear`: wall impacts, their Finnie wear and the dissipated power in bins along the
  walls; :mod:`.series`: smoothing of bin sequences;
- :mod:`.fits`: the decaying-sinusoid fit (off the gradient path); :mod:`.stats`: summaries
  and paired tests over ensembles (host).

The functions of the first four are importable from here (``measure.elastic_energy``).
"""

from . import fits, stats
from .balances import (
    angular_momentum,
    centroid,
    contact_dissipation,
    contact_pairs,
    coordination,
    elastic_energy,
    kinetic_energy,
    momentum,
    pair_overlaps,
    potential_energy,
    total_wall_force,
    wall_overlaps,
)
from .fields import (
    bin_index,
    chain_bins,
    collision_intensity,
    flow_through_line,
    granular_temperature,
    grid_sum,
    mixing_index,
    segment_bin_sum,
    segregation_index,
    surface_bins,
    to_body_frame,
)
from .series import smooth_sequence, smoothing_lambda
from .wear import finnie_wear, impact_wear_bins, wall_impacts, wall_power_bins, wear_rate

__all__ = [
    "fits",
    "stats",
    "kinetic_energy",
    "pair_overlaps",
    "wall_overlaps",
    "elastic_energy",
    "contact_pairs",
    "contact_dissipation",
    "potential_energy",
    "momentum",
    "angular_momentum",
    "coordination",
    "total_wall_force",
    "centroid",
    "segregation_index",
    "mixing_index",
    "segment_bin_sum",
    "surface_bins",
    "chain_bins",
    "flow_through_line",
    "to_body_frame",
    "bin_index",
    "grid_sum",
    "granular_temperature",
    "collision_intensity",
    "smoothing_lambda",
    "smooth_sequence",
    "finnie_wear",
    "impact_wear_bins",
    "wall_impacts",
    "wall_power_bins",
    "wear_rate",
]
