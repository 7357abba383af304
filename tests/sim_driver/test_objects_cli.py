"""`grasp-hal objects generate`: writes a file the evaluation's object-file loader takes,
and refuses bad arguments naming the option and its range."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from grasp_hal.cli import main
from grasp_hal.evaluation.cli import objects_of
from grasp_hal.sim_driver.object_families import generate
from grasp_hal.sim_driver.object_files import load_object_file


def test_generate_writes_an_object_file_the_evaluation_loads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "objs.json"
    assert main(["objects", "generate", "--count", "9", "--seed", "4", "--out", str(out)]) == 0
    assert f"wrote 9 objects to {out}" in capsys.readouterr().out
    specs = load_object_file(out)
    assert specs == [g.spec for g in generate(9, 4)]
    loaded = objects_of(argparse.Namespace(object=None, object_file=str(out)))
    assert [name for name, _ in loaded] == [s.name for s in specs]
    assert all(isinstance(spec, dict) and spec["parts"] for _, spec in loaded)
    assert len(json.loads(out.read_text())["objects"]) == 9


def test_generate_with_families(tmp_path: Path) -> None:
    out = tmp_path / "tools.json"
    assert main(["objects", "generate", "--count", "4", "--seed", "0", "--out", str(out),
                 "--families", "tool,paddle"]) == 0
    assert [s.name.split("-")[0] for s in load_object_file(out)] == ["tool", "paddle", "tool", "paddle"]


@pytest.mark.parametrize(("argv", "message"), [
    (["--count", "0", "--seed", "1"], "--count must be an integer in 1..1000, got 0"),
    (["--count", "5000", "--seed", "1"], "--count must be an integer in 1..1000, got 5000"),
    (["--count", "3", "--seed", "-2"], "--seed must be an integer in 0..4294967295, got -2"),
    (["--count", "3", "--seed", "1", "--families", "box,cone"],
     "--families must be a non-empty list of cylinder, box, capsule, ellipsoid, tool, tapered, paddle; "
     "got ['box', 'cone']"),
])
def test_bad_arguments_are_refused_naming_the_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    out = tmp_path / "objs.json"
    assert main(["objects", "generate", *argv, "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"grasp-hal objects generate: {message}"
    assert not out.exists()


def test_out_must_be_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["objects", "generate", "--count", "1", "--seed", "1", "--out", str(tmp_path / "o.toml")]) == 2
    assert "--out must be a .json file" in capsys.readouterr().err
