"""``fes-bench schema``: JSON Schema of protocol and study files for editors.

Reference: JSON Schema draft 2020-12 (``jsonschema``'s validator checks the schema itself), and
the loader: every shipped file validates; what the loader refuses for a structural reason
(unknown key, wrong type, a controller's unknown or mistyped parameter, an unknown tagged
node) the schema refuses too.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from fes_bench.cli import main

ROOT = Path(__file__).resolve().parents[3]
FILES = sorted((ROOT / "protocols").rglob("*.yaml"))


def _is_study(tree) -> bool:
    return "base" in tree and "perturb" in tree


@pytest.fixture(scope="module")
def validators(tmp_path_factory):
    out = {}
    for kind in ("protocol", "study"):
        path = tmp_path_factory.mktemp("schema") / f"{kind}.schema.json"
        assert main(["schema", kind, "--out", str(path)]) == 0
        schema = json.loads(path.read_text())
        jsonschema.Draft202012Validator.check_schema(schema)
        out[kind] = jsonschema.Draft202012Validator(schema)
    return out


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_every_shipped_file_validates(validators, path) -> None:
    tree = yaml.safe_load(path.read_text())
    errors = list(validators["study" if _is_study(tree) else "protocol"].iter_errors(tree))
    assert errors == [], [e.message for e in errors]


BROKEN = [
    ("unknown top-level key", lambda t: t.update(simulaton={"duration": 1.0})),
    ("string for a number", lambda t: t["simulation"].update(duration="ten")),
    ("unknown signal", lambda t: t["reference"]["r_elbow_flex"].update(signal={"sinus": {}})),
    ("unknown controller", lambda t: t["controller"].update(name="pdi")),
    ("unknown predictor parameter", lambda t: t["controller"]["params"].update(gama=1.0)),
    ("string predictor parameter", lambda t: t["controller"]["params"].update(k_c="high")),
    ("unknown variant block", lambda t: t["variants"]["pid"].update(controler={})),
    ("unknown tremor model", lambda t: t.update(tremor={"sinusoid": {}})),
    ("tremor parameter typo", lambda t: t["tremor"]["oscillatory_drive"].update(frequency=5.0)),
]


@pytest.mark.parametrize("case,change", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_protocols_are_refused(validators, tmp_path, capsys, case, change) -> None:
    tree = yaml.safe_load((ROOT / "protocols" / "tremor_postural_elbow.yaml").read_text())
    broken = copy.deepcopy(tree)
    change(broken)
    assert list(validators["protocol"].iter_errors(broken)), case
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(broken))
    assert main(["validate", str(f)]) == 2  # the loader agrees


def test_asmc_params_are_typed_in_the_schema(validators) -> None:
    tree = yaml.safe_load((ROOT / "protocols" / "asmc_arm26_tracking.yaml").read_text())
    tree["controller"]["params"]["grg"] = {"w3": 1.0}
    assert list(validators["protocol"].iter_errors(tree))


def test_study_schema_refuses_an_unknown_key(validators) -> None:
    tree = yaml.safe_load((ROOT / "protocols" / "study_tremor.yaml").read_text())
    tree["sampling"]["runz"] = 3
    assert list(validators["study"].iter_errors(tree))
