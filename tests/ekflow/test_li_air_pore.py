"""li_air_pore: electrolyte flow through a periodic cell of Li₂O₂-coated carbon grains.

No exact solution; the checks are the ones a battery model must pass:

- deposits narrow the pore: at fixed gravity, field and ζ the flow rate (superficial velocity)
  falls monotonically as ``deposit_fraction`` grows, and so does the permeability;
- the electro-osmotic contribution (flow rate minus that of gravity alone) changes sign with ζ;
  f is odd in ψ and ψ(-ζ) = -ψ(ζ), so it is exactly antisymmetric for the nonlinear model.
"""

import numpy as np

from ekflow.scenes import run_scene
from ekflow.scenes.li_air_pore import coated_radius


def pore(**overrides):
    dataset, result = run_scene("li_air_pore", {"nx": 32, "t_end": 0.1, **overrides})
    assert result.status == "ok", result.reason
    return dataset


def test_the_coating_fills_the_requested_share_of_the_pore():
    """2π(R² - R_c²) = φ_d (1 - 2πR_c²): R_c = 0.2, φ_d = 0.3 gives R = 0.28566."""
    radius = coated_radius(0.2, 0.3)
    assert abs(2 * np.pi * (radius**2 - 0.04) - 0.3 * (1 - 2 * np.pi * 0.04)) < 1e-12


def test_deposits_lower_the_flow_rate_monotonically():
    """deposit_fraction 0, 0.1, 0.2, 0.3, 0.4 at ζ = -2, E = 0.2: flow rate and permeability fall."""
    runs = [pore(deposit_fraction=fraction) for fraction in (0.0, 0.1, 0.2, 0.3, 0.4)]
    flow = np.array([float(run["flow_rate"]) for run in runs])
    permeability = np.array([float(run["permeability"]) for run in runs])
    porosity = np.array([float(run["porosity"]) for run in runs])
    assert np.all(np.diff(porosity) < 0)
    assert np.all(np.diff(flow) < 0), flow
    assert np.all(np.diff(permeability) < 0), permeability
    assert np.all(flow > 0)


def test_the_electroosmotic_part_changes_sign_with_zeta():
    """ζ = ±2 with E = 0.2: equal and opposite electro-osmotic flow rates, the same gravity part."""
    negative, positive = pore(zeta=-2.0), pore(zeta=2.0)
    eo_negative, eo_positive = float(negative["flow_rate_electroosmotic"]), float(positive["flow_rate_electroosmotic"])
    assert eo_negative > 0 > eo_positive, "U_HS = -ζE"
    assert abs(eo_negative + eo_positive) <= 1e-6 * abs(eo_negative)
    assert float(negative["flow_rate_gravity"]) == float(positive["flow_rate_gravity"])
    assert float(negative["total_charge"]) == -float(positive["total_charge"])
