"""Reading the YAML files a person writes (station files, calibrations, profile metadata, ranges).

PyYAML follows YAML 1.1, where `1e9` and `1.0e9` are strings (only `1.0e+9` is a float). A person who
writes `gain_volts_per_amp: 1.0e9` means a number, so every file nanofab reads goes through `load`,
which takes any decimal number in the usual notations (`1e9`, `1.0e9`, `1E-3`, `2.5`, `-.5`) as a
float, and otherwise behaves as `yaml.safe_load`: no tags that build objects, no code.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class NumberLoader(yaml.SafeLoader):
    """safe_load's loader, with floats as a person writes them."""


# Drop YAML 1.1's float resolver (it needs a sign in the exponent) and put ours in its place.
NumberLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:float"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
NumberLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def load(text: str) -> Any:
    """The document in `text`, as `yaml.safe_load` would give it but with every written number a number.

    Raises yaml.YAMLError for text that is not YAML, or that carries a tag naming a Python object.
    """
    return yaml.load(text, Loader=NumberLoader)
