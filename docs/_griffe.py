"""A griffe extension for the API reference (mkdocs.yml, mkdocstrings `extensions`).

Signatures read their defaults from the source, so `n_record: int = _D["n_record"]` would
show the lookup, not the value. This extension evaluates each default of the form
`NAME["key"]` in the function's own module and shows the value instead.
"""

import ast
import importlib
import re

import griffe

_LOOKUP = re.compile(r"^(\w+)\[(['\"]\w+['\"])\]$")


class RuntimeDefaults(griffe.Extension):
    def on_function_instance(self, *, func, **kwargs):
        for parameter in func.parameters:
            match = _LOOKUP.match(str(parameter.default)) if parameter.default else None
            if match:
                module = importlib.import_module(func.module.path)
                table = getattr(module, match.group(1))
                parameter.default = repr(table[ast.literal_eval(match.group(2))])
