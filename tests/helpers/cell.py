"""Test helper: scenario overrides that change the cell's model directives."""

import json

import yaml

import robot_models


def nist_directives() -> list[dict]:
    """The NIST cell's directives (robot_models/nist_cell.dmd.yaml) as plain YAML data."""
    with open(robot_models.CELL_DIRECTIVES) as f:
        return yaml.safe_load(f)["directives"]


def directives_override(files: dict[str, str] | None = None, extra=(), package_xml=()) -> str:
    """An override document (JSON, which YAML reads): the NIST cell's directives with the
    files of the models named in `files` replaced, then the `extra` directives."""
    directives = nist_directives()
    for directive in directives:
        model = directive.get("add_model")
        if model is not None and files and model["name"] in files:
            model["file"] = files[model["name"]]
    document = {"directives": directives + list(extra)}
    if package_xml:
        document["package_xml"] = list(package_xml)
    return json.dumps(document)
