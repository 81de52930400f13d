"""Griffe extensions for the API reference (mkdocs.yml, mkdocstrings `extensions`).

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


class FieldsInTheClassDocstring(griffe.Extension):
    """A class's fields are documented in its own docstring (`**Fields:**`), so their
    undocumented attribute entries would only repeat them: drop those entries."""

    def on_class_members(self, *, cls, **kwargs):
        if "**Fields:**" not in (cls.docstring.value if cls.docstring else ""):
            return
        for name, member in list(cls.members.items()):
            if member.is_attribute and not member.docstring:
                cls.del_member(name)
