"""Campaign-file features that reproduce hand-made experiments: seeds: graph, set lists and
graph edits in explicit cases, named choice levels (the runner itself: test_campaign.py)."""

import pathlib

import pytest

from dataflow.campaign import parse_campaign
from dataflow.campaign.plan import case_seed
from dataflow.graph import GraphError

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEMO = (ROOT / "graphs" / "demo.yaml").read_text()


@pytest.fixture
def seeded(tmp_path):
    (tmp_path / "g.yaml").write_text(DEMO.replace("name: demo", "name: demo\nseed: 5").replace("tau: 0.5", "tau: 0.25"))
    (tmp_path / "plain.yaml").write_text(DEMO)
    return tmp_path


def test_seeds_graph_runs_every_case_with_its_graph_files_seed_and_a_set_seed_wins(seeded):
    camp = parse_campaign("name: x\nseeds: graph\ngraphs: [g.yaml, plain.yaml]\n"
                          "factors: {controller.kp: [1.0, 2.0]}\n", base_dir=seeded)
    assert [c.seed for c in camp.cases()] == [5, 5, 0, 0]
    camp = parse_campaign("name: x\nseeds: graph\ncases:\n  - {graph: g.yaml, set: {seed: 9}}\n"
                          "  - {graph: g.yaml}\n", base_dir=seeded)
    assert [c.seed for c in camp.cases()] == [9, 5]


def test_seeds_default_to_one_per_case_from_the_campaign_seed(seeded):
    camp = parse_campaign("name: x\nseed: 3\ngraph: g.yaml\nfactors: {controller.kp: [1.0, 2.0]}\n",
                          base_dir=seeded)
    assert [c.seed for c in camp.cases()] == [case_seed(3, 0), case_seed(3, 1)]


def test_a_bad_seeds_value_is_one_line_naming_the_key(seeded):
    with pytest.raises(GraphError, match=r"^c\.yaml:2: seeds: expected case .* or graph .*, got 'grph'$"):
        parse_campaign("name: x\nseeds: grph\ngraph: g.yaml\n", file="c.yaml", base_dir=seeded)


def test_set_takes_a_list_of_mappings_merged_in_order_so_anchors_share_overrides(seeded):
    camp = parse_campaign("name: x\ncases:\n"
                          "  - {name: a, graph: g.yaml, set: &gains {controller.kp: 3.0, controller.ki: 1.0}}\n"
                          "  - {name: b, graph: g.yaml, set: [*gains, {controller.kp: 4.0, plant.tau: 0.25}]}\n",
                          base_dir=seeded)
    a, b = camp.cases()
    assert a.sets == ("controller.kp=3.0", "controller.ki=1.0")
    assert b.sets == ("controller.ki=1.0", "controller.kp=4.0", "plant.tau=0.25")


def test_edit_replaces_or_removes_graph_keys_that_set_cannot_reach(seeded):
    from dataflow.campaign.plan import load_case_graph
    camp = parse_campaign(
        "name: x\ncases:\n  - name: e\n    graph: g.yaml\n"
        "    edit: [{components.plant.params: {gain: 3.0}, clock.duration: 1s},\n"
        "           {record: false, components.setpoint.params: null}]\n"
        "    set: {controller.kp: 2.5}\n", base_dir=seeded)
    (case,) = camp.cases()
    assert case.edits[0] == ("components.plant.params", {"gain": 3.0})
    g = load_case_graph(case, list(case.sets))
    assert g.components["plant"].params.gain == 3.0
    assert g.components["plant"].params.tau == 0.5                # the whole mapping replaced (file: 0.25)
    assert g.components["controller"].params.kp == 2.5
    assert g.record is None and g.clock.duration_ns == 1_000_000_000
    assert "params" not in g.data["components"]["setpoint"]
    assert g.seed == 5


def test_a_bad_edit_is_one_line_naming_the_case_and_its_edit(seeded):
    text = ("name: x\ncases:\n  - {graph: g.yaml}\n"
            "  - {graph: g.yaml, edit: {components.controller.type: 'components.demo:Nope'}}\n")
    with pytest.raises(GraphError, match=r"^c\.yaml:4: cases\[1\]\.edit\.components\.controller\.type: g\.yaml: .*Nope"):
        parse_campaign(text, file="c.yaml", base_dir=seeded)
    with pytest.raises(GraphError, match=r"^c\.yaml:3: cases\[0\]\.edit\.components\.nothing: g\.yaml: .*g\.yaml \(edited\): components\.nothing: "
                       r"no such key to remove$"):
        parse_campaign("name: x\ncases:\n  - {graph: g.yaml, edit: {components.nothing: null}}\n",
                       file="c.yaml", base_dir=seeded)
    with pytest.raises(GraphError, match=r"^c\.yaml:3: cases\[0\]\.edit\.components\.nothing\.params: .*: "
                       r"components\.nothing\.params: no such key to remove$"):
        parse_campaign("name: x\ncases:\n  - {graph: g.yaml, edit: {components.nothing.params: null}}\n",
                       file="c.yaml", base_dir=seeded)
    with pytest.raises(GraphError, match=r"^c\.yaml:3: cases\[0\]\.set\[1\]: expected a mapping KEY: VALUE"):
        parse_campaign("name: x\ncases:\n  - {graph: g.yaml, set: [{controller.kp: 1.0}, 3]}\n",
                       file="c.yaml", base_dir=seeded)


def test_a_case_runs_its_edited_graph(seeded):
    from dataflow.campaign.case import run_case
    (seeded / "demo_metrics.py").write_text(
        "import json\nfrom dataflow.log import read_metadata\n"
        "def gain(log):\n"
        "    run = read_metadata(log)['dataflow.run']\n"
        "    return {'gain': json.loads(run['params'])['plant']['gain'], 'seed_run': int(run['seed'])}\n")
    camp = parse_campaign("name: x\nseeds: graph\nmetrics: demo_metrics:gain\nkeep_logs: none\ncases:\n"
                          "  - {graph: g.yaml, edit: {components.plant.params.gain: 3.5, clock.duration: 50ms}}\n",
                          base_dir=seeded)
    (case,) = camp.cases()
    row = run_case(camp, case, str(seeded / "out"))
    assert (row["error"], row["gain"], row["seed_run"], row["ticks"]) == ("", 3.5, 5, 10)


def test_a_choice_of_named_levels_shows_the_name_and_sets_the_value(seeded):
    camp = parse_campaign("name: x\ngraph: g.yaml\nsamples: 40\nseed: 1\nfactors:\n"
                          "  plant.tau: {choice: {slow: 1.0, fast: 0.125}}\n", base_dir=seeded)
    cases = camp.cases()
    names = {c.factors["plant.tau"] for c in cases}
    assert names == {"slow", "fast"}
    for c in cases:
        assert c.sets == ({"slow": "plant.tau=1.0", "fast": "plant.tau=0.125"}[c.factors["plant.tau"]],)
    # the same draws as a plain choice over the values: naming a level changes no case
    plain = parse_campaign("name: x\ngraph: g.yaml\nsamples: 40\nseed: 1\nfactors:\n"
                           "  plant.tau: {choice: [1.0, 0.125]}\n", base_dir=seeded)
    assert [c.sets for c in plain.cases()] == [c.sets for c in cases]


def test_a_named_level_may_be_a_mapping_of_nested_params():
    from dataflow.campaign.plan import load_case_graph
    camp = parse_campaign("name: x\ngraph: graphs/sil.yaml\nsamples: 6\nfactors:\n"
                          "  observer.noise: {choice: {none: {}, ins: {position: 0.01, angle: 0.00001}}}\n",
                          base_dir=ROOT)
    seen = {}
    for c in camp.cases():
        g = load_case_graph(c, list(c.sets))
        seen[c.factors["observer.noise"]] = g.components["observer"].params.noise
    assert (seen["none"].position, seen["none"].angle) == (0.0, 0.0)
    # 1e-05 is text to YAML 1.1: the value crosses as 1.0e-05, a number
    assert (seen["ins"].position, seen["ins"].angle, seen["ins"].speed) == (0.01, 1e-05, 0.0)


def test_the_summary_lists_choice_levels_in_the_files_order_and_a_hook_may_take_out(seeded):
    from dataflow.campaign.runner import CampaignOutcome
    from dataflow.campaign.summary import write_summary
    (seeded / "hook.py").write_text(
        "def tables(rows, out):\n"
        "    (out / 'extra.md').write_text(str(len(rows)))\n"
        "    return '## Extra\\n\\n' + ', '.join(r['case'] for r in rows)\n")
    camp = parse_campaign("name: x\ngraph: g.yaml\nsamples: 3\nsummary: hook:tables\nfactors:\n"
                          "  plant.tau: {choice: {slow: 1.0, fast: 0.125, mid: 0.5}}\n"
                          "criteria: {e: {below: 1.0}}\n", base_dir=seeded)
    rows = [{"case": c.id, "index": c.index, "graph": "g.yaml", "passed": c.factors["plant.tau"] != "fast",
             "error": "", "e": 0.5, **c.factors} for c in camp.cases()]
    out = seeded / "out"
    out.mkdir()
    notes = write_summary(camp, rows, out, CampaignOutcome(cases=3))
    text = (out / "summary.md").read_text()
    assert notes == []
    levels = [line.split(" | ")[0][2:] for line in text.split("## Pass rate per `plant.tau`")[1].splitlines()
              if line.startswith("| ") and "level" not in line]
    assert levels == ["slow", "fast", "mid"]
    assert "## Extra\n\n00000, 00001, 00002" in text and (out / "extra.md").read_text() == "3"
    assert "![pass_rates](figures/pass_rates.png)" in text and (out / "figures" / "pass_rates.png").stat().st_size


def test_x_keys_hold_anchors_and_are_otherwise_ignored(seeded):
    camp = parse_campaign("name: x\nx-gains:\n  stiff: &stiff {controller.kp: 4.0}\n"
                          "cases:\n  - {graph: g.yaml, set: *stiff}\n", base_dir=seeded)
    assert [c.sets for c in camp.cases()] == [("controller.kp=4.0",)]
    with pytest.raises(GraphError, match=r"^c\.yaml:2: y-gains: unknown key"):
        parse_campaign("name: x\ny-gains: 1\ngraph: g.yaml\n", file="c.yaml", base_dir=seeded)


def test_a_bad_named_level_is_named_by_its_line_and_a_good_one_passes(seeded):
    # every level is checked against the graph with its value (not its name) before anything runs
    text = "name: x\ngraph: g.yaml\nfactors:\n  plant.tau: {choice: {slow: 1.0, broken: -1.0}}\n"
    with pytest.raises(GraphError) as e:
        parse_campaign(text, file="c.yaml", base_dir=seeded)
    msg = str(e.value)
    assert msg.startswith("c.yaml:") and "\n" not in msg and msg.endswith("tau must be positive, got -1.0"), msg
    parse_campaign(text.replace("-1.0", "0.125"), file="c.yaml", base_dir=seeded)


@pytest.mark.parametrize("path", sorted((ROOT / "campaigns").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_campaign_file_is_valid(path):
    from dataflow.campaign import load_campaign
    camp = load_campaign(path)
    assert camp.cases()


def test_a_cases_own_factors_cross_that_case_alone_after_the_campaigns(seeded):
    # a study whose conditions differ in their axes: seeded conditions over seeds, a noise-free one once
    camp = parse_campaign("name: x\nfactors: {controller.kp: [1.0, 2.0]}\nx-seeds: {s: &seeds {plant.tau: [0.25, 0.5]}}\n"
                          "cases:\n  - {name: a, graph: g.yaml, set: {controller.ki: 3.0}, factors: *seeds}\n"
                          "  - {name: b, graph: plain.yaml}\n", base_dir=seeded)
    cases = camp.cases()
    assert [c.id for c in cases] == ["00000-a", "00001-a", "00002-a", "00003-a", "00004-b", "00005-b"]
    assert [c.sets for c in cases[:2]] == [("controller.ki=3.0", "controller.kp=1.0", "plant.tau=0.25"),
                                           ("controller.ki=3.0", "controller.kp=1.0", "plant.tau=0.5")]
    assert [c.factors for c in cases[3:5]] == [{"controller.kp": 2.0, "plant.tau": 0.5}, {"controller.kp": 1.0}]
    assert camp.factor_names == ["controller.kp", "plant.tau"]
    assert camp.axis("plant.tau") == [0.25, 0.5] and camp.axis("controller.kp") == [1.0, 2.0]


def test_a_bad_case_factor_is_one_line_naming_it(seeded):
    def fails(text, pattern):
        with pytest.raises(GraphError, match=pattern):
            parse_campaign(text, file="c.yaml", base_dir=seeded)
    head = "name: x\ncases:\n"
    fails(head + "  - {graph: g.yaml, factors: {plant.tau: [0.25, -1.0]}}\n",
          r"^c\.yaml:3: cases\[0\]\.factors\.plant\.tau\[1\]: g\.yaml: .*tau must be positive, got -1\.0$")
    fails(head + "  - {graph: g.yaml, factors: {plant.tau: {uniform: [0.1, 0.2]}}}\n",
          r"^c\.yaml:3: cases\[0\]\.factors\.plant\.tau: a case's own factors are grid axes .*campaign's factors:$")
    fails(head + "  - {graph: g.yaml, factors: [0.25]}\n", r"^c\.yaml:3: cases\[0\]\.factors: expected a mapping KEY: \[values\]")
    fails(head + "  - {graph: g.yaml, factors: {plant.tau: []}}\n",
          r"^c\.yaml:3: cases\[0\]\.factors\.plant\.tau: a grid axis needs at least one value$")
    fails("name: x\nfactors: {plant.tau: [0.25]}\n" + head[8:] + "  - {graph: g.yaml, factors: {plant.tau: [0.5]}}\n",
          r"^c\.yaml:4: cases\[0\]\.factors\.plant\.tau: already a factor of the campaign")
    fails(head + "  - {graph: g.yaml, factors: {plant.nope: [1.0]}}\n", r"^c\.yaml:3: cases\[0\]\.factors\.plant\.nope: g\.yaml: ")


def test_the_summary_tables_a_cases_own_factor_by_its_levels(seeded):
    from dataflow.campaign.runner import CampaignOutcome
    from dataflow.campaign.summary import write_summary
    camp = parse_campaign("name: x\ncases:\n  - {graph: g.yaml, factors: {plant.tau: [0.5, 0.25]}}\n"
                          "  - {graph: g.yaml, factors: {plant.tau: [0.25, 1.0]}}\n", base_dir=seeded)
    rows = [{"case": c.id, "index": c.index, "graph": "g.yaml", "passed": True, "error": "", **c.factors}
            for c in camp.cases()]
    out = seeded / "out"
    out.mkdir()
    write_summary(camp, rows, out, CampaignOutcome(cases=4), figures=False)
    text = (out / "summary.md").read_text().split("## Pass rate per `plant.tau`")[1]
    assert [line.split(" | ")[0][2:] for line in text.splitlines() if line.startswith("| ") and "level" not in line] \
        == ["0.5", "0.25", "1.0"]
