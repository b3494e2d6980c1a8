"""Graphs and logs written before the components moved into packages still run and report."""

import pytest

import components
from dataflow.graph import parse_graph
from dataflow.replay import graph_from_log
from dataflow.resolve import resolve_name
from tests.kit import ROOT


@pytest.mark.parametrize("old, new", sorted(components.MOVED.items()))
def test_every_moved_name_resolves_to_the_object_at_its_new_place(old, new):
    assert resolve_name(old) is resolve_name(new)


@pytest.mark.parametrize("log", sorted((ROOT / "data").glob("*.mcap")), ids=lambda p: p.name)
def test_the_shipped_drives_graphs_resolve_with_their_old_names(log):
    text, base, _ = graph_from_log(log)
    assert "components.vehicle" in text or "components.vehicle_mb" in text   # written before the move
    g = parse_graph(text, file=str(log), base_dir=base)
    mods = {c.cls.__module__ for c in g.components.values()}
    assert mods & {"components.plant.vehicle", "components.plant.multibody"}
    assert "components.reference.driver" in mods
