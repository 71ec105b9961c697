"""The front door is typed (issue 26.4): py.typed ships, every lazy package has an
``__init__.pyi`` that matches its exports table (written by ``python -m surfanim._lazy``), and a
type checker sees the signatures of ``surfanim.synthesize`` and the rest instead of ``Any``."""

import importlib
import re
from pathlib import Path

import pytest

from surfanim._lazy import lazy_packages, stub_text

SRC = Path(__file__).resolve().parents[1] / "src" / "surfanim"


def test_every_lazy_package_has_its_stub_up_to_date():
    packages = lazy_packages()
    assert "surfanim" in packages and "surfanim.graph" in packages and len(packages) >= 10
    for package in packages:
        path = Path(importlib.import_module(package).__file__).with_suffix(".pyi")
        assert path.exists(), f"{package}: no {path.name}; run python -m surfanim._lazy"
        assert path.read_text() == stub_text(package), f"{path} is stale; run python -m surfanim._lazy"
    assert (SRC / "py.typed").exists()


def test_every_name_a_stub_promises_exists_at_run_time():
    """Each re-export is the object its module defines, whatever was imported before: a name
    that is also a submodule's (surfanim.io's ingest) would be the module once that is
    imported."""
    for package in lazy_packages():
        module = importlib.import_module(package)
        text = Path(module.__file__).with_suffix(".pyi").read_text()
        promised = re.findall(r"^from (\S+) import (\w+) as \2$", text, re.M)
        assert promised
        for source, name in promised:
            value = getattr(importlib.import_module(source), name)
            assert getattr(module, name) is value, (package, name)
        listed = re.findall(r'^    "(\w+)",$', text, re.M)
        assert sorted(listed) == sorted(module.__all__), package


def test_a_type_checker_sees_the_front_doors_signatures(tmp_path):
    api = pytest.importorskip("mypy.api")
    script = tmp_path / "user.py"
    script.write_text(
        "import surfanim\n"
        "reveal_type(surfanim.synthesize)\n"
        "reveal_type(surfanim.graph.optimal_path)\n"
        "reveal_type(surfanim.SurfaceMotionGraph.from_database)\n"
        "db = surfanim.build_studio()\n"
        "reveal_type(db)\n"
        "surfanim.synthesize(db, [('stand', 0)], distance='far')\n"
    )
    out, _, _ = api.run([str(script), "--cache-dir", str(tmp_path / "cache"), "--no-error-summary"])
    revealed = re.findall(r'Revealed type is "(.*)"', out)
    assert len(revealed) == 4 and not any(r == "Any" for r in revealed), out
    assert "-> surfanim.api.Synthesis" in revealed[0] and revealed[3] == "surfanim.data.database.Database"
    # A wrong argument is caught before anything runs.
    assert 'Argument "distance" to "synthesize" has incompatible type "str"' in out, out
