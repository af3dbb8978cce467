"""The drawings, from the FSPA documents and records alone: marks, layout, curves, escaping."""

from __future__ import annotations

from typing import Any

from ui_html import Elements

from skillbank.automata import to_fspa
from skillbank.sim import world_signature
from skillbank.spec import parse
from skillbank.ui.diagram import Diagram, EdgeLine, StateNode, fspa_diagram, layers, render_diagram
from skillbank.ui.plots import nice_ticks, render_plot, training_series
from skillbank.ui.svg import Svg

GRID = "skillbank/GridWorld-v0"


def _fspa(spec: str) -> dict[str, Any]:
    sig = world_signature(GRID)
    return to_fspa(parse(spec, sig), sig).to_json()


def test_initial_final_and_trap_states_are_marked_as_the_fspa_says() -> None:
    doc = _fspa("!b U r")  # reaching b before r fails: a trap
    drawn = Elements(render_diagram(fspa_diagram(doc)))
    marked = {
        mark: {int(s["data-state"]) for s in drawn.having("g", mark)}
        for mark in ("state", "initial", "final", "trap")
    }
    assert marked == {
        "state": {s["id"] for s in doc["states"]},
        "initial": {doc["initial"]},
        "final": {s["id"] for s in doc["states"] if s["final"]},
        "trap": {s["id"] for s in doc["states"] if s["trap"]},
    }
    assert len(marked["trap"]) == 1 and len(marked["final"]) == 1


def test_the_layout_is_deterministic_and_every_forward_edge_goes_right() -> None:
    doc = _fspa("F(r & F(g & F b))")
    first, second = (render_diagram(fspa_diagram(doc)) for _ in range(2))
    assert first == second
    stacks = layers(fspa_diagram(doc))
    layer = {q: i for i, stack in enumerate(stacks) for q in stack}
    assert sorted(layer) == list(range(doc["n_states"]))
    for e in doc["edges"]:  # a sequence makes progress only: no edge goes back
        assert e["src"] == e["dst"] or layer[e["dst"]] > layer[e["src"]]
    assert [len(s) for s in stacks] == [1, 1, 1, 1]


def test_cycles_and_unreachable_states_still_get_a_place() -> None:
    d = Diagram(
        states=(
            StateNode(0, "0", initial=True),
            StateNode(1, "1"),
            StateNode(2, "2"),
            StateNode(3, "3"),
        ),
        edges=(EdgeLine(0, 1, "a"), EdgeLine(1, 2, "b"), EdgeLine(2, 0, "c"), EdgeLine(2, 2, "d")),
    )
    assert layers(d) == [[0], [1], [2], [3]]  # the edge 2 -> 0 closes a cycle; 3 is unreached
    svg = render_diagram(d)
    assert len(Elements(svg).having("g", "edge")) == 4


def test_text_put_in_a_drawing_is_escaped() -> None:
    svg = Svg(10, 10, "x", 'a "label" <b>')
    svg.text(0, 0, "<script>&", "t")
    svg.title("</title><g>")
    out = svg.close()
    assert "<script>" not in out and "&lt;script&gt;&amp;" in out
    assert "&lt;/title&gt;&lt;g&gt;" in out and "aria-label='a \"label\" &lt;b&gt;'" in out


def test_training_curves_come_from_the_record() -> None:
    record = {
        "return_curve": [[100, 0.5], [200, 1.5], [300, "nan?"]],
        "history": [
            {"steps": 5000, "return": 0.1, "success": 0.0},
            {"steps": 10000, "success": 0.5},
        ],
    }
    series = training_series(record)
    assert [(s.name, s.points) for s in series] == [
        ("mean return", ((100.0, 0.5), (200.0, 1.5))),
        ("evaluation return", ((5000.0, 0.1),)),
        ("evaluation success", ((5000.0, 0.0), (10000.0, 0.5))),
    ]
    assert training_series({"return_curve": []}) == []
    plot = render_plot(series[:1], "updates")
    assert plot.count("<polyline") == 1 and ">updates</text>" in plot
    assert nice_ticks(0, 1) == [0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert nice_ticks(0, 999_936) == [0, 200_000, 400_000, 600_000, 800_000]
