"""The general sweep. PLACEHOLDER: being implemented (issue 2)."""

from __future__ import annotations


def sweep(start_profile, end_profile, guide, twist=0.0, scale=None):
    raise NotImplementedError("sweep is being implemented (issue 2)")
