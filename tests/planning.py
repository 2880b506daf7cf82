"""A test helper: one FFF layer's ordered paths from its regions (features, then order)."""

from lipro_fff.planner import features, ordered_paths


def layer_paths(region, above, below, index, height, settings, pos=(0.0, 0.0), covered=None):
    """The extrusion paths of one layer in print order, starting from ``pos``."""
    work = features(region, above, below, index, height, settings, covered=covered)
    return ordered_paths(work, index, height, settings, pos)
