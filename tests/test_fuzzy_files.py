"""Rule-table files of both orders: each system loads back as its own class, bit for bit, or is refused.

The oracle of every round trip is the original object: its ``evaluate`` on random inputs must equal
the loaded system's, exactly.
"""

import json

import numpy as np
import pytest

from genfuzzy import fuzzy
from genfuzzy.fuzzy import FuzzySystem, LinearFuzzySystem


def _scaled(rng, R, n):
    return dict(
        centers=rng.uniform(0.0, 1.0, (R, n)),
        widths=rng.uniform(0.3, 1.5, (R, n)),
        outputs=rng.normal(0.0, 10.0, R),
        input_offset=rng.normal(0.0, 1.0, n),
        input_scale=rng.uniform(0.5, 3.0, n),
        input_names=tuple(f"in{i}" for i in range(n)),
        output_name="u(k-3)",
        metadata={"generation": 7, "cost": 0.25},
    )


def make_linear(seed=0, R=7, n=6) -> LinearFuzzySystem:
    rng = np.random.default_rng(seed)
    return LinearFuzzySystem(**_scaled(rng, R, n), slopes=rng.normal(0.0, 20.0, (R, n)))


def make_constant(seed=0, R=7, n=6) -> FuzzySystem:
    return FuzzySystem(**_scaled(np.random.default_rng(seed), R, n))


def _inputs(system, seed=1, N=200):
    """Physical inputs over and beyond the rules (some samples fire no rule)."""
    rng = np.random.default_rng(seed)
    return system.input_offset + system.input_scale * rng.uniform(-0.5, 1.5, (N, system.n_inputs))


def _assert_same_system(loaded, original):
    assert type(loaded) is type(original)
    names = ["centers", "widths", "outputs", "input_offset", "input_scale"]
    if isinstance(original, LinearFuzzySystem):
        names.append("slopes")
    for name in names:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(original, name), err_msg=name)
    assert loaded.input_names == original.input_names and loaded.output_name == original.output_name
    assert loaded.metadata == original.metadata
    x = _inputs(original)
    out, unfired = loaded.evaluate(x, return_unfired=True)
    want, want_unfired = original.evaluate(x, return_unfired=True)
    assert np.array_equal(out, want)  # bit for bit
    assert np.array_equal(unfired, want_unfired) and unfired.any() and not unfired.all()


def _legacy_linear_table(system: LinearFuzzySystem) -> dict:
    """A first-order table written with the zero-order format tag (``"consequent": "linear"``)."""
    data = system.to_dict()
    data["format"] = fuzzy.FORMAT_TAG
    data["consequent"] = "linear"
    return data


def test_first_order_file_loads_back_as_itself_through_every_loader(tmp_path):
    system = make_linear()
    path = tmp_path / "model.json"
    system.save(path)
    assert json.loads(path.read_text())["format"] == fuzzy.LINEAR_FORMAT_TAG
    for loaded in (fuzzy.load_system(path), LinearFuzzySystem.load(path), fuzzy.load_system(str(path))):
        _assert_same_system(loaded, system)
    _assert_same_system(LinearFuzzySystem.from_dict(system.to_dict()), system)
    _assert_same_system(fuzzy.system_from_dict(system.to_dict()), system)


def test_zero_order_file_loads_back_as_itself_through_every_loader(tmp_path):
    system = make_constant()
    path = tmp_path / "model.json"
    system.save(path)
    assert json.loads(path.read_text())["format"] == fuzzy.FORMAT_TAG == "genfuzzy.FuzzySystem"
    for loaded in (fuzzy.load_system(path), FuzzySystem.load(path)):
        _assert_same_system(loaded, system)
    _assert_same_system(fuzzy.system_from_dict(system.to_dict()), system)


def test_a_class_refuses_the_file_of_the_other_order(tmp_path):
    linear, constant = tmp_path / "linear.json", tmp_path / "constant.json"
    make_linear().save(linear)
    make_constant().save(constant)
    with pytest.raises(ValueError, match="first-order.*load_system"):
        FuzzySystem.load(linear)  # slopes would be dropped
    with pytest.raises(ValueError, match="first-order.*load_system"):
        FuzzySystem.from_dict(make_linear().to_dict())
    with pytest.raises(ValueError, match="zero-order.*load_system"):
        LinearFuzzySystem.load(constant)  # slopes would be invented
    with pytest.raises(ValueError, match="zero-order.*load_system"):
        LinearFuzzySystem.from_dict(make_constant().to_dict())


def test_legacy_first_order_file_is_loaded_by_what_it_holds(tmp_path):
    system = make_linear(seed=3)
    path = tmp_path / "legacy.json"
    path.write_text(json.dumps(_legacy_linear_table(system)))
    _assert_same_system(fuzzy.load_system(path), system)
    _assert_same_system(LinearFuzzySystem.load(path), system)
    with pytest.raises(ValueError, match="first-order"):
        FuzzySystem.load(path)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["rules"][2].pop("slopes"), "rule 2 must have 'slopes'"),
        (lambda d: d["rules"][0].update(slopes=[1.0, 2.0]), r"rule 0 must have n_inputs = 6 slopes"),
        (
            lambda d: d["rules"][1].update(slopes=[1.0, "a", 0, 0, 0, 0]),
            r"rule 1 slopes\[1\] must be a number",
        ),
        (lambda d: d.update(consequent="quadratic"), "'consequent' must be"),
    ],
)
@pytest.mark.parametrize("legacy", [False, True], ids=["tagged", "legacy"])
def test_broken_first_order_tables_are_refused_by_every_loader(tmp_path, edit, match, legacy):
    system = make_linear()
    data = _legacy_linear_table(system) if legacy else system.to_dict()
    edit(data)
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))
    for load in (fuzzy.load_system, LinearFuzzySystem.load):
        with pytest.raises(ValueError, match=match) as info:
            load(path)
        assert type(info.value) is ValueError
    with pytest.raises(ValueError, match="first-order|'consequent' must be"):
        FuzzySystem.load(path)


def test_zero_order_table_with_slopes_in_some_rules_is_refused(tmp_path):
    data = make_constant().to_dict()
    data["rules"][0]["slopes"] = [0.0] * 6
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))
    for load in (fuzzy.load_system, LinearFuzzySystem.load):
        with pytest.raises(ValueError, match="rule 1 must have 'slopes'"):
            load(path)
    with pytest.raises(ValueError, match="first-order"):
        FuzzySystem.load(path)


def test_unknown_format_tag_is_refused(tmp_path):
    data = make_linear().to_dict()
    data["format"] = "genfuzzy.QuadraticFuzzySystem"
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))
    for load in (fuzzy.load_system, FuzzySystem.load, LinearFuzzySystem.load):
        with pytest.raises(ValueError, match="not a fuzzy system: 'format' must be"):
            load(path)


def test_load_system_reports_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="not a valid fuzzy-system JSON file"):
        path = tmp_path / "cut.json"
        make_linear().save(path)
        path.write_text(path.read_text()[:100])
        fuzzy.load_system(path)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    for load in (fuzzy.load_system, LinearFuzzySystem.load):
        with pytest.raises(ValueError, match="not UTF-8 text"):
            load(binary)


def test_identified_first_order_model_survives_its_file(tmp_path):
    """The model the identifier returns by default (first order) through the file the CLI writes."""
    from genfuzzy.identification import IdentifierConfig, identify, regressor_rows, valid_indices

    config = IdentifierConfig(n_rules=4)
    assert config.consequent == "linear"
    spec = config.regressor
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-10.0, 10.0, 30), 4)
    y = np.cumsum(np.cumsum(u)) * 1e-4
    k = valid_indices(y.size, spec)
    X = regressor_rows(y, u, k, spec, 0.05)
    result = identify(X, u[k - spec.lead], config, rng, 2, snapshot_at=())
    path = tmp_path / "identification-model.json"
    result.system.save(path)
    loaded = fuzzy.load_system(path)
    assert type(loaded) is LinearFuzzySystem
    assert np.array_equal(loaded(X), result.system(X))
    assert np.any(loaded.slopes != 0.0)  # the slopes a zero-order reading would drop


# ----------------------------------------------------------------------------------------------
# First-order evaluation
# ----------------------------------------------------------------------------------------------


def test_first_order_evaluation_matches_its_plain_reference():
    rng = np.random.default_rng(8)
    P, R, n, N = 3, 9, 4, 120
    c = rng.uniform(0, 1, (P, R, n))
    w = rng.uniform(0.1, 0.8, (P, R, n))
    y = rng.normal(0, 5, (P, R))
    a = rng.normal(0, 5, (P, R, n))
    x = rng.uniform(-0.5, 1.5, (N, n))
    out, unfired = fuzzy.evaluate_linear(c, w, y, a, x, return_unfired=True)
    ref, ref_unfired = fuzzy.evaluate_linear_reference(c, w, y, a, x, return_unfired=True)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
    assert np.array_equal(unfired, ref_unfired) and unfired.any() and not unfired.all()
    # zero slopes: exactly the paper's center average, up to the order of the sums
    np.testing.assert_allclose(
        fuzzy.evaluate_linear(c, w, y, np.zeros_like(a), x), fuzzy.evaluate_population(c, w, y, x), rtol=1e-12
    )


def test_first_order_rule_output_by_hand():
    # one rule, one input: y + a (x - c) wherever it fires
    system = LinearFuzzySystem([[0.5]], [[2.0]], [1.5], slopes=[[4.0]])
    assert system.evaluate(np.array([0.75])) == 1.5 + 4.0 * 0.25
    assert system(np.array([[0.0], [1.0]])).tolist() == [1.5 - 2.0, 1.5 + 2.0]


def test_first_order_genes_round_trip():
    system = make_linear(R=3, n=2)
    genes = system.to_genes()
    assert genes.shape == (fuzzy.n_genes_linear(3, 2),) == (3 * 2 * 3 + 3,)
    c, w, y, a = fuzzy.decode_linear(genes, 3, 2)
    for got, want in ((c, system.centers), (w, system.widths), (y, system.outputs), (a, system.slopes)):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="genes must have 21 entries"):
        fuzzy.decode_linear(genes[:-1], 3, 2)


@pytest.mark.parametrize(
    "slopes, match",
    [
        (np.zeros((7, 5)), r"slopes must have shape \(7, 6\)"),
        (np.full((7, 6), np.nan), "slopes must be finite"),
    ],
)
def test_first_order_system_validates_its_slopes(slopes, match):
    fields = _scaled(np.random.default_rng(0), 7, 6)
    with pytest.raises(ValueError, match=match):
        LinearFuzzySystem(**fields, slopes=slopes)
    with pytest.raises(ValueError, match=r"x must have shape \(N, 6\)"):
        make_linear()(np.zeros((3, 5)))


def test_membership_is_listed_once():
    assert fuzzy.__all__.count("triangular_membership") == 1
    assert len(fuzzy.__all__) == len(set(fuzzy.__all__))
