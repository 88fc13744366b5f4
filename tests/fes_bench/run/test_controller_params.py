"""Every controller block of every shipped protocol and study is checked strictly at ``validate``.

Reference: issue 14, bar 2. For each block (a protocol's ``controller``, each variant's, each
study's ``controllers`` entry) two broken copies: an unknown ``params`` key, and a string where
the controller's ``Params`` declares a number. Each must be refused by ``fes-bench validate``
with exit code 2 and a message naming the key's full path.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from pathlib import Path
from typing import Any

import pytest
import yaml

from fes_bench.cli import main
from fes_bench.controllers import CONTROLLERS
from fes_bench.protocol.schema import field_type

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"


def _is_study(tree: Any) -> bool:
    return isinstance(tree, dict) and "base" in tree and "perturb" in tree


def blocks() -> list[tuple[Path, tuple[Any, ...], str, dict[str, Any]]]:
    """(file, path of the block in the tree, key path printed in errors, block)."""
    out = []
    for f in sorted(PROTOCOLS.rglob("*.yaml")):
        tree = yaml.safe_load(f.read_text())
        if _is_study(tree):
            for i, entry in enumerate(tree.get("controllers") or []):
                if isinstance(entry, dict):
                    out.append((f, ("controllers", i), f"controllers[{i}]", entry))
            continue
        if isinstance(tree.get("controller"), dict):
            out.append((f, ("controller",), "controller", tree["controller"]))
        for name, variant in (tree.get("variants") or {}).items():
            if isinstance(variant, dict) and isinstance(variant.get("controller"), dict):
                out.append((f, ("variants", name, "controller"), f"variants.{name}.controller", variant["controller"]))
    return out


BLOCKS = blocks()


def _numeric_field(params_type: type, given: dict[str, Any]) -> str | None:
    """A parameter the controller declares as a number (one the block sets, if any)."""
    hints = typing.get_type_hints(params_type, include_extras=True)
    numeric = [f.name for f in dataclasses.fields(params_type)
               if field_type(hints[f.name]) is float
               or float in typing.get_args(field_type(hints[f.name]))]
    for name in numeric:
        if name in given:
            return name
    return numeric[0] if numeric else None


def _write_broken(tmp_path: Path, source: Path, where: tuple[Any, ...], change) -> Path:
    tree = yaml.safe_load(source.read_text())
    node = tree
    for key in where:
        node = node[key]
    change(node)
    if _is_study(tree):
        tree["base"] = str((source.parent / tree["base"]).resolve())
    else:
        for j, ref in (tree.get("reference") or {}).items():  # CSV references are relative to the file
            sig = ref.get("signal", {})
            if "csv" in sig and "path" in sig["csv"]:
                sig["csv"]["path"] = str((source.parent / sig["csv"]["path"]).resolve())
    out = tmp_path / source.name
    out.write_text(yaml.safe_dump(tree, sort_keys=False))
    return out


def test_blocks_were_found() -> None:
    # 17 protocol files and 2 studies ship; every one with a controller has a block here
    assert len(BLOCKS) >= 30
    assert {b[3].get("name") for b in BLOCKS} >= {"pid", "predictor", "predictor_mimo", "asmc", "asmc_torque", "cmc",
                                                  "open_loop"}


def test_every_registered_controller_declares_typed_params() -> None:
    for name, cls in CONTROLLERS.items():
        assert cls.Params is not None and dataclasses.is_dataclass(cls.Params), name
        assert cls.Params.__dataclass_params__.frozen, name


@pytest.mark.parametrize("source,where,label,block", BLOCKS, ids=[f"{b[0].stem}:{b[2]}" for b in BLOCKS])
def test_unknown_key_is_refused(tmp_path, capsys, source, where, label, block) -> None:
    def change(node: dict[str, Any]) -> None:
        node.setdefault("params", {})
        node["params"] = dict(node["params"] or {}, no_such_gain=1.0)

    f = _write_broken(tmp_path, source, where, change)
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{label}.params.no_such_gain: unknown key" in err, err


def _string_target(block: dict[str, Any]) -> str | None:
    return _numeric_field(CONTROLLERS[block.get("name", "open_loop")].Params, dict(block.get("params") or {}))


STRING_BLOCKS = [b for b in BLOCKS if _string_target(b[3]) is not None]


def test_blocks_without_a_numeric_parameter_have_none_to_break() -> None:
    """The blocks the string test leaves out are those of controllers that declare no number."""
    left_out = {b[3].get("name", "open_loop") for b in BLOCKS if b not in STRING_BLOCKS}
    assert left_out <= {"none", "open_loop"}
    for name in left_out:
        assert _numeric_field(CONTROLLERS[name].Params, {}) is None


@pytest.mark.parametrize("source,where,label,block", STRING_BLOCKS, ids=[f"{b[0].stem}:{b[2]}" for b in STRING_BLOCKS])
def test_string_for_a_number_is_refused(tmp_path, capsys, source, where, label, block) -> None:
    key = _string_target(block)

    def change(node: dict[str, Any]) -> None:
        node["params"] = dict(copy.deepcopy(node.get("params") or {}), **{key: "1e-7x"})

    f = _write_broken(tmp_path, source, where, change)
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{label}.params.{key}: expected" in err and "1e-7x" in err, err
