"""Rigid transforms. PLACEHOLDER: being implemented (issue 2)."""

from __future__ import annotations


def transform(obj, thx=0.0, thy=0.0, thz=0.0, dx=0.0, dy=0.0, dz=0.0):
    raise NotImplementedError("transform is being implemented (issue 2)")
