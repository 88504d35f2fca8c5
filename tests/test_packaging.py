"""What ``pip install .`` installs: every package of robobs, not only those an editable install
happens to find (a subpackage missing from ``[tool.setuptools] packages`` installs without
error and fails at the first import)."""

import tomllib

from conftest import ROOT


def test_every_package_of_robobs_is_listed_for_installation():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {".".join(init.parent.relative_to(ROOT).parts)
             for init in (ROOT / "robobs").rglob("__init__.py")}
    assert "robobs.controllers" in found
    assert listed == found
