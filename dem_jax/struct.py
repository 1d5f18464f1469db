"""Frozen dataclass pytrees.

``@pytree_dataclass`` makes a frozen dataclass whose array fields are pytree leaves and
whose fields declared with ``static()`` are part of the treedef (hashed, compared, never
traced). ``.replace(**kw)`` is the functional update.
"""

from __future__ import annotations

import dataclasses

import jax


def static(**kwargs):
    """A dataclass field that lives in the treedef instead of being a leaf."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


def pytree_dataclass(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    data = [f.name for f in fields if not f.metadata.get("static", False)]
    meta = [f.name for f in fields if f.metadata.get("static", False)]
    jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)

    def replace(self, **kwargs):
        return dataclasses.replace(self, **kwargs)

    cls.replace = replace
    return cls
