"""Tools around identification: simulation, evaluation against a truth, grids, plots."""
