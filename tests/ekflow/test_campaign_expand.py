"""A campaign's runs and their content-hash keys."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

import solver
from ekflow.campaigns import CampaignError, expand_runs, load_campaign, run_key
from ekflow.scenes import SCENES


def _campaign(tmp_path: Path, sweep: str, parameters: str = "{nx: 12, t_end: 0.05}"):
    path = tmp_path / "c.yaml"
    path.write_text(f"name: c\nscene: taylor_green\nparameters: {parameters}\nsweep:\n{sweep}output: {tmp_path / 'out'}\n")
    return load_campaign(path)


def test_the_key_is_sha256_of_canonical_json_of_scene_parameters_and_solver_version() -> None:
    parameters = SCENES["taylor_green"].resolve({"nx": 12, "Re": 10})
    canonical = json.dumps(
        {"scene": "taylor_green", "parameters": parameters, "solver_version": solver.__version__},
        sort_keys=True,
        separators=(",", ":"),
    )
    expected = hashlib.sha256(canonical.encode()).hexdigest()[:16]
    assert run_key("taylor_green", parameters, solver.__version__) == expected
    assert len(expected) == 16 and int(expected, 16) >= 0
    # the order parameters are given in does not matter; any value or the version does
    assert run_key("taylor_green", dict(reversed(list(parameters.items()))), solver.__version__) == expected
    assert run_key("taylor_green", {**parameters, "Re": 10.5}, solver.__version__) != expected
    assert run_key("taylor_green", parameters, solver.__version__ + "1") != expected


def test_grid_is_a_cartesian_product_crossed_with_the_zip_rows(tmp_path: Path) -> None:
    campaign = _campaign(
        tmp_path,
        "  grid:\n    Re: [1.0, 10.0, 100.0]\n    scheme: [implicit1, implicit2]\n"
        "  zip:\n    h_per_dx: [0.75, 1.0]\n    dt: [0.002, 0.001]\n",
    )
    runs = expand_runs(campaign)
    assert len(runs) == 3 * 2 * 2
    assert [run.index for run in runs] == list(range(12))
    assert len({run.key for run in runs}) == 12
    assert runs[0].swept == {"Re": 1.0, "scheme": "implicit1", "h_per_dx": 0.75, "dt": 0.002}
    assert runs[-1].swept == {"Re": 100.0, "scheme": "implicit2", "h_per_dx": 1.0, "dt": 0.001}
    assert runs[-1].grid_index == (2, 1) and runs[-1].zip_index == 1
    # the fixed parameters and the scene's defaults are in every run's resolved parameters
    assert runs[5].parameters == SCENES["taylor_green"].resolve({"nx": 12, "t_end": 0.05, **runs[5].swept})
    # the same campaign expands to the same keys: this is what makes a rerun skip
    assert [run.key for run in expand_runs(campaign)] == [run.key for run in runs]


def test_a_zip_alone_gives_one_run_per_row(tmp_path: Path) -> None:
    runs = expand_runs(_campaign(tmp_path, "  zip:\n    nx: [8, 12, 16]\n", "{t_end: 0.05}"))
    assert [run.swept for run in runs] == [{"nx": 8}, {"nx": 12}, {"nx": 16}]
    assert [run.grid_index for run in runs] == [(), (), ()]


def test_a_value_equal_to_the_default_is_the_same_run_as_leaving_it_out(tmp_path: Path) -> None:
    default = SCENES["taylor_green"].parameter("scheme").default
    with_default = expand_runs(_campaign(tmp_path, f"  grid:\n    scheme: [{default}]\n"))[0]
    parameters = SCENES["taylor_green"].resolve({"nx": 12, "t_end": 0.05})
    assert with_default.key == run_key("taylor_green", parameters, solver.__version__)


def test_two_spellings_of_one_value_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CampaignError, match=r"sweep.grid.Re\[1\]: value 1.0 is given twice"):
        _campaign(tmp_path, "  grid:\n    Re: [1, 1.0]\n")
