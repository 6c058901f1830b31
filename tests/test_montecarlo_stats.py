"""Statistics and plots of Monte Carlo results (jaxhinf.montecarlo._summary, ._plots)."""

import json
import math
import re
import time

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy import stats as sps

from jaxhinf.montecarlo import FieldSummary, Summary, bootstrap_ci, summarize
from jaxhinf.montecarlo._bootstrap import (
    _EXACT_LIMIT,
    Statistic,
    _exact_moments,
    _grouped_moments,
    jackknife_acceleration,
    quantile_replicates,
)
from jaxhinf.montecarlo._plots import plot_convergence, plot_histogram


def _binomial_tol(p, reps, sigmas=3.0):
    return sigmas * math.sqrt(p * (1 - p) / reps)


def _coverage(draw, truth, statistic, n, reps, method, n_bootstrap=1000):
    """Coverage and (misses below, misses above) of bootstrap_ci over ``reps`` samples."""
    rng = np.random.default_rng(123)
    low_miss = high_miss = 0
    for r in range(reps):
        lo, hi = bootstrap_ci(draw(rng, n), statistic, n_bootstrap=n_bootstrap, seed=r, method=method)
        low_miss += truth < lo
        high_miss += truth > hi
    return 1 - (low_miss + high_miss) / reps, low_miss, high_miss


# --------------------------------------------------------------------------------------------
# bootstrap intervals


def test_percentile_interval_of_the_mean_covers_at_the_nominal_rate():
    cover, _, _ = _coverage(lambda r, n: r.standard_normal(n), 0.0, "mean", 50, 400, "percentile")
    assert abs(cover - 0.95) <= _binomial_tol(0.95, 400)


def test_bca_beats_percentile_for_the_mean_of_a_skewed_sample():
    # the exponential's right skew makes the percentile interval miss high far more often than
    # low; BCa's bias correction and acceleration move the interval right (Efron 1987)
    draw = lambda r, n: r.exponential(size=n)  # noqa: E731
    pct, pct_low, pct_high = _coverage(draw, 1.0, "mean", 30, 400, "percentile")
    bca, bca_low, bca_high = _coverage(draw, 1.0, "mean", 30, 400, "bca")
    assert bca > pct
    assert abs(bca_high - bca_low) < abs(pct_high - pct_low)
    assert abs(bca - 0.95) <= _binomial_tol(0.95, 400) + 0.01


def test_quantile_intervals_cover_the_true_quantile():
    reps = 300
    for q in (0.05, 0.5, 0.95):
        truth = sps.norm.ppf(q)
        cover, _, _ = _coverage(lambda r, n: r.standard_normal(n), truth, q, 1000, reps, "bca")
        assert abs(cover - 0.95) <= _binomial_tol(0.95, reps), q


def test_quantile_replicates_follow_the_plain_bootstrap():
    # the order-statistic draw must give the same distribution as resampling and np.quantile
    rng = np.random.default_rng(4)
    x = rng.exponential(size=300)
    b = 20_000
    brute_idx = np.random.default_rng(5).integers(0, x.size, size=(b, x.size))
    for q in (0.05, 0.5, 0.93, 1.0):
        brute = np.quantile(x[brute_idx], q, axis=1)
        fast = quantile_replicates(np.sort(x), q, b, np.random.default_rng(6))
        sd = brute.std()
        if q == 1.0:
            assert np.all(np.isin(fast, x)) and fast.max() == x.max()
        assert abs(fast.mean() - brute.mean()) < 4 * sd * math.sqrt(2 / b), q
        assert fast.std() == pytest.approx(sd, rel=0.05), q
        np.testing.assert_allclose(
            np.quantile(fast, [0.025, 0.975]), np.quantile(brute, [0.025, 0.975]), atol=0.2 * sd
        )


@pytest.mark.parametrize("kind", ["normal", "lognormal"])
def test_grouped_moment_bootstrap_matches_the_exact_one(kind):
    rng = np.random.default_rng(1)
    x = rng.standard_normal(10_000) if kind == "normal" else rng.lognormal(size=10_000)
    b = 2000
    exact_mean, exact_var = _exact_moments(x, b, np.random.default_rng(2))
    grouped_mean, grouped_var = _grouped_moments(x, b, np.random.default_rng(3))
    for exact, grouped in ((exact_mean, grouped_mean), (exact_var, grouped_var)):
        # sd of an sd estimate from b draws is about sd / sqrt(2 b) (1.6 %)
        assert grouped.std() == pytest.approx(exact.std(), rel=0.08)
        assert abs(grouped.mean() - exact.mean()) < 0.15 * exact.std()
        np.testing.assert_allclose(
            np.quantile(grouped, [0.025, 0.975]),
            np.quantile(exact, [0.025, 0.975]),
            atol=0.25 * exact.std(),
        )


def test_analytic_jackknife_acceleration_matches_the_brute_force_jackknife():
    x = np.random.default_rng(7).gamma(2.0, size=200)
    xs = np.sort(x)

    def accel(kind, q=0.5, func=None):
        return jackknife_acceleration(x, xs, Statistic(kind, q, func), np.random.default_rng(0))

    assert accel("mean") == pytest.approx(accel("callable", func=np.mean), rel=1e-9)
    std = lambda s, axis: np.std(s, axis=axis, ddof=1)  # noqa: E731
    var = lambda s, axis: np.var(s, axis=axis, ddof=1)  # noqa: E731
    assert accel("std") == pytest.approx(accel("callable", func=std), rel=1e-9)
    assert accel("var") == pytest.approx(accel("callable", func=var), rel=1e-9)
    for q in (0.0, 0.1, 0.37, 0.5, 0.9, 1.0):
        quantile = lambda s, axis, q=q: np.quantile(s, q, axis=axis)  # noqa: E731
        assert accel("quantile", q) == pytest.approx(
            accel("callable", func=quantile), rel=1e-9, abs=1e-12
        ), q
    assert accel("mean") > 0  # right skew


def test_subsampled_jackknife_acceleration_scales_with_sqrt_n():
    x = np.random.default_rng(8).exponential(size=40_000)  # a = skewness / (6 sqrt n) = 1/600
    stat = Statistic("callable", func=np.mean)
    sub = jackknife_acceleration(x, x, stat, np.random.default_rng(0))
    exact = jackknife_acceleration(x, x, Statistic("mean"), None)
    assert exact == pytest.approx(2 / (6 * math.sqrt(x.size)), rel=0.15)
    assert sub == pytest.approx(exact, rel=0.35)


def test_bootstrap_interval_of_the_mean_agrees_with_the_t_interval_for_large_n():
    rng = np.random.default_rng(9)
    for n in (5_000, 100_000):  # the exact and the grouped resampling
        f = summarize({"x": rng.normal(3.0, 2.0, size=n)}, n_bootstrap=1000).fields["x"]
        half = (f.mean_ci[1] - f.mean_ci[0]) / 2
        assert half == pytest.approx(sps.t.ppf(0.975, n - 1) * f.std / math.sqrt(n))
        np.testing.assert_allclose(f.mean_ci_bootstrap, f.mean_ci, atol=0.12 * half)
        assert f.std_ci[0] < 2.0 < f.std_ci[1]


def test_callable_statistic_and_degenerate_sample():
    x = np.random.default_rng(10).standard_normal(500)
    lo, hi = bootstrap_ci(x, np.median, n_bootstrap=500, method="bca")
    lo2, hi2 = bootstrap_ci(x, "median", n_bootstrap=500, method="bca")
    assert lo < np.median(x) < hi
    assert (hi - lo) == pytest.approx(hi2 - lo2, rel=0.25)  # same interval, other resampling
    for method in ("percentile", "bca"):
        assert tuple(bootstrap_ci(np.full(20, 3.0), "std", method=method)) == (0.0, 0.0)
        assert tuple(bootstrap_ci(np.full(20, 3.0), 0.9, method=method)) == (3.0, 3.0)


def test_bootstrap_ci_is_deterministic_given_the_seed():
    x = np.random.default_rng(11).lognormal(size=3000)
    for statistic in ("mean", "std", 0.9, np.mean):
        a = bootstrap_ci(x, statistic, n_bootstrap=300, seed=5, method="bca")
        assert a == bootstrap_ci(x, statistic, n_bootstrap=300, seed=5, method="bca")
        assert a != bootstrap_ci(x, statistic, n_bootstrap=300, seed=6, method="bca")


def test_wider_confidence_gives_a_wider_interval():
    x = np.random.default_rng(12).standard_normal(400)
    lo90, hi90 = bootstrap_ci(x, "std", confidence=0.9)
    lo99, hi99 = bootstrap_ci(x, "std", confidence=0.99)
    assert lo99 < lo90 < x.std(ddof=1) < hi90 < hi99


# --------------------------------------------------------------------------------------------
# summaries


def test_bias_relative_bias_and_rmse_against_known_values():
    pattern = np.tile([-1.0, 1.0], 500)  # mean 0, mean square 1
    s = summarize({"g": 2.5 + pattern}, truth={"g": 2.0}, n_bootstrap=100)
    f = s.fields["g"]
    assert f.mean == pytest.approx(2.5)
    assert f.bias == pytest.approx(0.5)
    assert f.relative_bias == pytest.approx(0.25)
    assert f.rmse == pytest.approx(math.sqrt(0.25 + 1.0))
    assert f.bias_ci == pytest.approx((f.mean_ci[0] - 2.0, f.mean_ci[1] - 2.0))
    assert f.min == -1.0 + 2.5 and f.max == 1.0 + 2.5
    assert f.quantiles[0.5] == pytest.approx(2.5)
    # a scalar truth for the single floating field; the status codes do not count as one
    s2 = summarize({"g": 2.5 + pattern, "status": np.zeros(1000, int)}, truth=2.0, n_bootstrap=100)
    assert s2.fields["g"].bias == pytest.approx(0.5)
    zero = summarize({"g": 2.5 + pattern}, truth=0.0, n_bootstrap=10).fields["g"]
    assert math.isnan(zero.relative_bias) and zero.bias == pytest.approx(2.5)


def test_truth_for_elements_of_small_trailing_arrays():
    rng = np.random.default_rng(13)
    u = rng.normal([0.0, 5.0], 1.0, size=(2000, 2))
    s = summarize({"u": u}, truth={"u": [0.0, 5.0]}, n_bootstrap=100)
    assert set(s.fields) == {"u[0]", "u[1]"}
    assert s.fields["u[1]"].truth == 5.0 and abs(s.fields["u[1]"].bias) < 0.15
    s = summarize({"u": u}, truth={"u[1]": 4.0}, n_bootstrap=100)
    assert s.fields["u[0]"].truth is None
    assert s.fields["u[1]"].bias == pytest.approx(u[:, 1].mean() - 4.0)


def test_nonfinite_values_are_excluded_and_counted():
    rng = np.random.default_rng(14)
    clean = rng.standard_normal(1000)
    dirty = np.concatenate([clean[:400], [np.nan] * 5, [np.inf, -np.inf], clean[400:]])
    a = summarize({"g": dirty}, truth={"g": 0.0}, n_bootstrap=200).fields["g"]
    b = summarize({"g": clean}, truth={"g": 0.0}, n_bootstrap=200).fields["g"]
    assert a.n == 1000 and a.n_nonfinite == 7 and b.n_nonfinite == 0
    # same field name, same seed: the finite values give exactly the clean summary
    assert {**a.to_dict(), "n_nonfinite": 0} == b.to_dict()
    assert np.isfinite([a.mean, a.std, a.max, a.min, a.rmse, *a.std_ci]).all()


def test_all_nan_field_warns_and_reports_nan():
    results = {"bad": np.full(50, np.nan), "good": np.arange(50.0)}
    with pytest.warns(RuntimeWarning, match=r"field 'bad': 0 finite value\(s\) among 50"):
        s = summarize(results, truth={"bad": 1.0}, n_bootstrap=50)
    bad = s.fields["bad"]
    assert bad.n == 0 and bad.n_nonfinite == 50
    assert math.isnan(bad.mean) and math.isnan(bad.std) and math.isnan(bad.quantiles[0.5])
    assert s.fields["good"].mean == pytest.approx(24.5)
    d = json.loads(s.to_json())
    assert d["fields"]["bad"]["mean"] is None and d["fields"]["bad"]["n"] == 0


def test_integer_and_boolean_leaves_get_counts():
    status = np.array([0] * 90 + [2] * 7 + [-1] * 3)
    s = summarize(
        {"status": status, "ok": status == 0, "codes": np.stack([status, -status], 1)},
        n_bootstrap=10,
    )
    assert s.fields == {}
    assert s.counts["status"].counts == {-1: 3, 0: 90, 2: 7}
    assert s.counts["status"].n == 100
    assert s.counts["ok"].counts == {0: 10, 1: 90}
    assert s.counts["codes[1]"].counts == {-2: 7, 0: 90, 1: 3}


def test_pytree_names_selection_and_skipped_leaves():
    rng = np.random.default_rng(15)
    results = {
        "gamma": rng.standard_normal(100),
        "est": {"a": rng.standard_normal(100), "b": rng.standard_normal((100, 2))},
        "u": rng.standard_normal((100, 2, 256)),
        "label": "run-1",
    }
    s = summarize(results, n_bootstrap=20)
    assert list(s.fields) == ["gamma", "est.a", "est.b[0]", "est.b[1]"]
    assert any("`u`" in note and "512" in note for note in s.notes)
    assert any("`label`" in note for note in s.notes)
    assert list(summarize(results, fields="est", n_bootstrap=20).fields) == [
        "est.a",
        "est.b[0]",
        "est.b[1]",
    ]
    assert list(summarize(results, fields=["est.a", "gamma"], n_bootstrap=20).fields) == [
        "est.a",
        "gamma",
    ]
    # truth for a field left out by `fields`, or skipped, is ignored
    s = summarize(results, truth={"gamma": 0.0, "u": 0.0}, fields=["est.a"], n_bootstrap=20)
    assert s.fields["est.a"].truth is None
    # a list, and a bare array
    assert list(summarize([results["gamma"], results["gamma"]], n_bootstrap=20).fields) == [
        "0",
        "1",
    ]
    assert list(summarize(results["gamma"], n_bootstrap=20).fields) == ["value"]


def test_fields_are_seeded_by_name():
    rng = np.random.default_rng(16)
    g = rng.standard_normal(300)
    alone = summarize({"g": g}, n_bootstrap=200).fields["g"]
    together = summarize({"h": g + 1, "g": g}, n_bootstrap=200).fields["g"]
    assert alone == together
    other = summarize({"g": g}, n_bootstrap=200, seed=1).fields["g"]
    assert other.mean == alone.mean and other.mean_ci_bootstrap != alone.mean_ci_bootstrap


def test_markdown_report():
    rng = np.random.default_rng(17)
    results = {"gamma": rng.normal(1.0, 0.1, 400), "status": np.zeros(400, int)}
    s = summarize(results, truth={"gamma": 1.0}, n_bootstrap=100)
    md = s.to_markdown()
    assert str(s) == md
    lines = md.splitlines()
    header = next(line for line in lines if line.startswith("| field"))
    assert "bias [CI]" in header and "RMSE" in header and "q0.95 [CI]" in header
    row = next(line for line in lines if line.startswith("| `gamma`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == len(header.strip("|").split("|"))
    assert cells[1] == "400" and cells[3].startswith(f"{s.fields['gamma'].mean:.4g} ± ")
    assert "- `status` (n=400) counts: running: 400" in lines  # code 0 of the status table
    no_truth = summarize(results, n_bootstrap=100).to_markdown()
    assert "bias" not in no_truth and "RMSE" not in no_truth


def test_json_round_trip(tmp_path):
    rng = np.random.default_rng(18)
    results = {
        "gamma": np.r_[rng.standard_normal(200), np.nan],
        "status": np.arange(201) % 3,
        "u": rng.standard_normal((201, 40)),
    }
    s = summarize(results, truth={"gamma": 0.0}, quantiles=(0.1, 0.9), n_bootstrap=50)
    assert isinstance(s, Summary) and isinstance(s.fields["gamma"], FieldSummary)
    path = tmp_path / "summary.json"
    text = s.to_json(path)
    assert json.loads(text) == s.to_dict()
    assert json.loads(path.read_text()) == s.to_dict()
    d = s.to_dict()
    assert d["fields"]["gamma"]["quantiles"]["0.9"]["value"] == s.fields["gamma"].quantiles[0.9]
    assert d["fields"]["gamma"]["n_nonfinite"] == 1
    assert d["counts"]["status"]["counts"] == {"0": 67, "1": 67, "2": 67}
    assert len(d["notes"]) == 1
    with pytest.warns(RuntimeWarning):
        nan_summary = summarize({"g": np.full(3, np.nan)}, n_bootstrap=5)
    assert "NaN" not in nan_summary.to_json()  # strict JSON: null, not NaN


def test_summarize_is_fast_for_a_large_field():
    x = np.random.default_rng(19).lognormal(size=200_000)
    assert x.size * 200 > _EXACT_LIMIT  # the grouped path
    start = time.perf_counter()
    f = summarize({"x": x}, n_bootstrap=200, method="bca").fields["x"]
    assert time.perf_counter() - start < 10.0
    assert f.mean_ci_bootstrap[0] < f.mean < f.mean_ci_bootstrap[1]


def test_bootstrap_ci_is_fast_for_a_million_samples():
    x = np.random.default_rng(20).lognormal(size=1_000_000)
    start = time.perf_counter()
    for statistic in ("mean", "std", 0.95):
        lo, hi = bootstrap_ci(x, statistic, n_bootstrap=1000, method="bca")
        assert lo < hi
    assert time.perf_counter() - start < 15.0


# --------------------------------------------------------------------------------------------
# plots


def test_plot_histogram_lines():
    x = np.random.default_rng(21).normal(1.0, 0.1, 500)
    ax = plot_histogram(np.r_[x, np.nan], truth=1.05, label="gamma", bins=20)
    labels = [line.get_label() for line in ax.lines]
    assert labels == [f"mean {x.mean():.4g}", "truth 1.05"]
    assert ax.lines[0].get_xdata()[0] == pytest.approx(x.mean())
    assert ax.lines[1].get_xdata()[0] == 1.05
    assert len(ax.patches) == 1  # the stepfilled histogram
    assert any("1 non-finite" in t.get_text() for t in ax.get_legend().get_texts())
    _fig, own = plt.subplots()
    assert plot_histogram(x, ax=own, density=False) is own
    assert [line.get_label().split()[0] for line in own.lines] == ["mean"]
    assert own.get_ylabel() == "count"
    plt.close("all")


def test_plot_convergence_curve_and_band():
    x = np.random.default_rng(22).normal(2.0, 0.5, 50_000)
    ax = plot_convergence(x, truth=2.0)
    assert ax.get_xscale() == "log"
    assert [line.get_label() for line in ax.lines] == ["running mean", "truth"]
    k, running = ax.lines[0].get_data()
    assert len(k) <= 2000 and k[0] == 1 and k[-1] == x.size
    assert running[-1] == pytest.approx(x.mean())
    assert running[0] == pytest.approx(x[0])
    assert ax.lines[1].get_ydata()[0] == 2.0
    (band,) = ax.collections
    top = band.get_paths()[0].vertices[:, 1].max()
    bottom = band.get_paths()[0].vertices[:, 1].min()
    assert bottom < x.mean() < top
    # at n the band is the mean ± 1.96 SE; early on it is wider, so the extremes are bounds
    assert top - bottom > 2 * 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    plt.close("all")


# --------------------------------------------------------------------------------------------
# errors at the boundary


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"x": []}, ValueError, "x must hold at least one value, got an empty array"),
        ({"x": np.ones((3, 2))}, ValueError, r"x must be a 1-d sample, got shape \(3, 2\)"),
        ({"x": ["a", "b"]}, TypeError, "x must hold real numbers"),
        ({"x": [1.0, np.nan]}, ValueError, r"x holds 1 NaN/Inf value\(s\) out of 2"),
        ({"confidence": 1.0}, ValueError, r"confidence must be in \(0, 1\).*got 1.0"),
        ({"confidence": 0}, ValueError, r"confidence must be in \(0, 1\).*got 0"),
        ({"confidence": "95%"}, TypeError, "confidence must be a number"),
        ({"n_bootstrap": 0}, ValueError, "n_bootstrap must be an integer >= 1, got 0"),
        ({"n_bootstrap": 10.0}, TypeError, "n_bootstrap must be an integer >= 1, got 10.0"),
        ({"method": "bc"}, ValueError, r"method must be one of \['percentile', 'bca'\], got 'bc'"),
        ({"statistic": "mode"}, ValueError, "statistic must be one of .* got 'mode'"),
        ({"statistic": 1.5}, ValueError, r"statistic \(a quantile level\) must be in \[0, 1\]"),
        ({"statistic": None}, TypeError, "statistic must be .* got None"),
        ({"statistic": "std", "x": [1.0]}, ValueError, "'std' needs at least 2 values"),
        ({"statistic": lambda s, axis: s}, TypeError, "must reduce samples of shape"),
    ],
)
def test_bootstrap_ci_errors(kwargs, error, match):
    args = {"x": np.arange(10.0), "statistic": "mean", "n_bootstrap": 10, **kwargs}
    with pytest.raises(error, match=match):
        bootstrap_ci(**args)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"truth": {"gamma": 0.0, "nope": 1.0}}, ValueError, r"truth names \['nope'\], not fields"),
        ({"truth": 1.0}, ValueError, r"truth is a single value but results have 2 floating"),
        ({"truth": {"status": 0}}, ValueError, "truth names 'status', an integer field"),
        ({"truth": {"u": [1.0, 2.0, 3.0]}}, ValueError, r"truth\['u'\] has shape \(3,\)"),
        ({"truth": {"gamma": np.nan}}, ValueError, r"truth\['gamma'\] must be finite"),
        ({"truth": {"gamma": "x"}}, TypeError, r"truth\['gamma'\] must be a real number"),
        ({"fields": ["gamma", "gama"]}, ValueError, "fields names 'gama', which is not in"),
        ({"quantiles": (0.5, 1.5)}, ValueError, r"quantiles must be in \[0, 1\], got 1.5"),
        ({"confidence": 95}, ValueError, r"confidence must be in \(0, 1\)"),
        ({"n_bootstrap": -1}, ValueError, "n_bootstrap must be an integer >= 1"),
        ({"method": "BCa"}, ValueError, "method must be one of"),
        ({"seed": -1}, TypeError, "seed must be a non-negative integer or None"),
    ],
)
def test_summarize_errors(kwargs, error, match):
    results = {
        "gamma": np.arange(10.0),
        "u": np.ones((10, 2)),
        "status": np.zeros(10, int),
    }
    with pytest.raises(error, match=match):
        summarize(results, **{"n_bootstrap": 10, **kwargs})


@pytest.mark.parametrize("plot", [plot_histogram, plot_convergence])
def test_plot_errors(plot):
    with pytest.raises(ValueError, match=r"x must be a 1-d sample, got shape \(2, 2\)"):
        plot(np.ones((2, 2)))
    with pytest.raises(ValueError, match="x must hold at least one finite value, got 3"):
        plot(np.full(3, np.nan))
    with pytest.raises(ValueError, match="truth must be a finite real number or None"):
        plot(np.ones(3), truth=np.nan)


def test_markdown_prints_enough_digits_to_show_each_interval():
    rng = np.random.default_rng(0)
    x = 36.26 + 1e-6 * rng.standard_normal(2000)  # a spread far below four digits
    line = summarize({"g": x}, n_bootstrap=200).to_markdown().splitlines()[4]
    for cell in line.strip("|").split("|")[5:]:  # the quantile columns: value [lo, hi]
        value, lo, hi = (float(v) for v in re.findall(r"[-0-9.e+]+", cell))
        assert lo < hi and lo <= value <= hi, cell  # three different printed numbers
    mean, half = re.search(r"\| ([0-9.]+) ± ([0-9.e-]+) \|", line).groups()
    assert float(half) < 1e-6 and abs(float(mean) - x.mean()) < float(half)


def test_counts_are_named_where_the_study_names_them():
    s = summarize({"g": np.ones(4), "status": np.array([1, 2, 2, 2])},
                  labels={"status": {1: "converged", 2: "max_iter"}}, n_bootstrap=10)  # fmt: skip
    assert "- `status` (n=4) counts: converged: 1, max_iter: 3" in s.to_markdown()
    assert s.to_dict()["counts"]["status"]["labels"] == {"1": "converged", "2": "max_iter"}
