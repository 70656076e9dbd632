"""The study's defaults, read from their one home: workflow/schemas/config.schema.yaml.

Physics, numerics and the run-level defaults (dt, t_end, the reference velocity)
live in mps/params.py; the schema's top-level run keys must agree with them
(tests/test_study.py checks it).
"""

import functools
from pathlib import Path

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "workflow" / "schemas" / "config.schema.yaml"


@functools.lru_cache(maxsize=1)
def schema():
    import yaml
    if not SCHEMA_PATH.exists():
        raise FileNotFoundError(f"the study's config schema {SCHEMA_PATH} is missing: mps.study reads its "
                                "defaults from it (install the project from its checkout: pip install -e .)")
    return yaml.safe_load(SCHEMA_PATH.read_text())


def default(*keys):
    """The schema default of a config key, e.g. default("optimal_k", "rel_tol")."""
    node = schema()
    for key in keys:
        node = node["properties"][key]
    if "default" not in node:
        raise KeyError(f"config key {'.'.join(keys)} has no default in {SCHEMA_PATH.name}")
    return node["default"]


def section_defaults(section):
    """{key: default} of every key of a config section that has one."""
    props = schema()["properties"][section]["properties"]
    return {k: v["default"] for k, v in props.items() if "default" in v}


def schema_problems(config):
    """What in a config the schema refuses, one line each: where ('flow.cases.0') and what
    (jsonschema's message), not the schema itself, which Snakemake's own error prints
    whole. Every problem at once, so that one run of the workflow lists them all."""
    import jsonschema
    validator = jsonschema.Draft202012Validator(schema())
    out = []
    quoted = False
    for e in sorted(validator.iter_errors(config), key=lambda e: [str(p) for p in e.absolute_path]):
        where = ".".join(str(p) for p in e.absolute_path) or "(top level)"
        out.append(f"{where}: {e.message}")
        quoted |= e.validator == "type" and _reads_as_scalar(e.instance)
    if quoted:
        # `--config 'flow={angle_deg: 30}'`: Snakemake reads the values inside as strings
        out.append("(a number or switch in quotes: `snakemake --config` reads values nested in a "
                   "section as strings; give them in a --configfile overlay, README 'The study')")
    return out + non_finite_problems(config)


def _reads_as_scalar(value):
    """A string that YAML would read as a number or a boolean ('30', '0.7', 'true')."""
    import yaml
    if not isinstance(value, str):
        return False
    try:
        return isinstance(yaml.safe_load(value), (int, float, bool))
    except yaml.YAMLError:
        return False


def non_finite_problems(node, where=""):
    """Every NaN or infinity in a config, by where it is: the schema's minimum and maximum
    do not catch a NaN (it fails no comparison), so `angle_k.k: [.nan, 10]` had passed and
    then stopped the workflow at a missing file named k=nan."""
    import math
    if isinstance(node, dict):
        return [p for key, v in node.items()
                for p in non_finite_problems(v, f"{where}.{key}" if where else str(key))]
    if isinstance(node, (list, tuple)):
        return [p for i, v in enumerate(node) for p in non_finite_problems(v, f"{where}.{i}")]
    if isinstance(node, float) and not math.isfinite(node):
        return [f"{where or '(top level)'}: {node!r} is not a finite number"]
    return []
